"""The cost of the load-time data check (rlpd_cli/data/checks.py) against the load it guards.

    python -m benchmarks.speed.data_check [TASK] [--synthetic N]

For TASK (default pointmaze-medium, whose dataset must be local: `rlpd data generate pointmaze-medium`):
times opening the dataset from its .npy cache (the baseline: what every run does), the check on those
memory-mapped arrays (what a first load of a new or changed file adds), and the cached answer (every later
load), best of 5 each; prints the figures and the ratios. `--synthetic N` also checks N random transitions
of HalfCheetah's shape (17 / 6) held in RAM, for a per-million-transitions figure.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.speed.quickstart_split import cpu_name
from rlpd_cli.data.checks import check_episodes, checked
from rlpd_cli.data.offline import RawEpisodes
from rlpd_cli.data.store import load_raw
from rlpd_cli.tasks.registry import get_task


def best(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("task", nargs="?", default="pointmaze-medium")
    parser.add_argument("--synthetic", type=int, default=1_000_000)
    args = parser.parse_args()
    task = get_task(args.task)
    refs = task.dataset_refs
    label = f"task {task.name} ({' + '.join(refs)})"
    task.make_env(0).close()  # the env's action bounds, as load_dataset has them
    bounds = task._cache["action_bounds"]
    raw = load_raw(refs, label)  # builds the .npy cache once if needed
    opened = best(lambda: load_raw(refs, label))
    check = best(lambda: check_episodes(raw, label, bounds))
    checked(raw, label, bounds)  # records the answer beside the cache
    cached = best(lambda: checked(raw, label, bounds))
    mb = (raw.observations.nbytes + raw.actions.nbytes + raw.rewards.nbytes) / 2**20
    print(f"CPU: {cpu_name()}")
    print(f"{task.dataset}: {raw.size:,} transitions, {len(raw.episode_lengths):,} episodes, obs {raw.observations.shape[1]}, "
          f"act {raw.actions.shape[1]}, {mb:.1f} MiB checked")
    print(f"open from the .npy cache (baseline): {opened * 1e3:.1f} ms")
    print(f"check, first load of the file:       {check * 1e3:.1f} ms  ({check / opened:.1f}x the open)")
    print(f"check, answered from checks.json:     {cached * 1e3:.2f} ms  ({cached / opened:.2f}x the open)")
    if args.synthetic:
        n, episodes = args.synthetic, max(1, args.synthetic // 1000)
        rng = np.random.default_rng(0)
        fake = RawEpisodes(rng.standard_normal((n + episodes, 17), dtype=np.float32),
                           rng.uniform(-1, 1, (n, 6)).astype(np.float32), rng.standard_normal(n, dtype=np.float32),
                           np.zeros(n, bool), np.full(episodes, n // episodes, np.int64))
        seconds = best(lambda: check_episodes(fake, "synthetic", (np.full(6, -1.0), np.full(6, 1.0))), repeats=3)
        print(f"check of {n:,} synthetic transitions (obs 17, act 6, in RAM): {seconds * 1e3:.0f} ms "
              f"({seconds / n * 1e6 * 1e3:.0f} ms per million)")


if __name__ == "__main__":
    main()
