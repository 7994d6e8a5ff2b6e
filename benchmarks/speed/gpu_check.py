"""The GPU check: does rlpd run on this GPU, how fast is the paper-size update, and do 4 workers share it?

    python -m benchmarks.speed.gpu_check --out gpu-check                       # on a GPU machine, ≤ 8 min
    python -m benchmarks.speed.gpu_check --out gpu-check --official PATH       # + the official learner's update
    python -m benchmarks.speed.gpu_check --out gpu-check --allow-cpu --tiny    # every part on a CPU, tiny sizes

Four parts, each writing into --out:

1. devices.json: what JAX sees (backend, devices, memory). Without a GPU the later parts are skipped, with a
   message saying so, unless --allow-cpu.
2. update-<learner>-<config>.json: the paper-size update (configs `locomotion`: E 10, Z 2, 2 × 256 LayerNorm,
   batch 256, UTD 20, and `antmaze`: 3 × 256, Z 1), each learner in its own process: the first (compiling)
   call, then the median seconds per env step over interleaved rounds. `ours` always; `official` when
   --official points at a clone of ikostrikov/rlpd whose imports work there (benchmarks/parity/official_learner.py).
3. suite/: a short paper-size suite (`halfcheetah-medium-replay-gen`, the locomotion preset, 4 seeds) run by
   `rlpd run --workers 4`, all four workers on the one GPU; nvidia-smi.csv samples each process's GPU memory
   while it runs. suite.json: env steps/s per run, peak GPU memory per worker, peak host RSS, and whether any
   run failed or ran out of memory.
4. summary.json and summary.md: all of it in one place; the last line printed is summary.json.

The GPU machine has no package index: benchmarks/speed/GPU_CHECK.md says which wheels to carry and how to run
this there. Each part has a time limit (--part-timeout) so the whole check ends inside its budget.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = {
    # the paper's Table 1 with Table 2's locomotion and antmaze rows
    "locomotion": dict(ensemble_size=10, num_min_qs=2, num_layers=2, hidden_dim=256, critic_layer_norm=True,
                       utd=20, batch_size=256, backup_entropy=True),
    "antmaze": dict(ensemble_size=10, num_min_qs=1, num_layers=3, hidden_dim=256, critic_layer_norm=True,
                    utd=20, batch_size=256, backup_entropy=False),
}
TINY = dict(ensemble_size=2, hidden_dim=16, utd=2, batch_size=16)
OBS_DIM, ACT_DIM = 17, 6  # HalfCheetah's
SUITE_TASK = "halfcheetah-medium-replay-gen"


def devices() -> dict[str, Any]:
    import jax

    out: dict[str, Any] = {"backend": jax.default_backend(), "jax": jax.__version__, "devices": []}
    for d in jax.devices():
        entry = {"platform": d.platform, "kind": d.device_kind, "id": d.id}
        try:
            stats = d.memory_stats() or {}
            entry["bytes_limit"] = stats.get("bytes_limit")
        except Exception:  # noqa: BLE001 - a backend without memory stats
            pass
        out["devices"].append(entry)
    return out


def config_for(name: str, tiny: bool) -> Any:
    from rlpd_cli.agents.config import AgentConfig

    fields = dict(CONFIGS[name], offline_ratio=0.0)
    if tiny:
        fields.update(TINY)
    return AgentConfig(**fields)


def random_batch(cfg: Any, seed: int = 1) -> dict[str, Any]:
    import numpy as np

    rng = np.random.default_rng(seed)
    u, b = cfg.utd, cfg.batch_size
    obs = rng.normal(size=(2, u, b, OBS_DIM)).astype(np.float32)
    return {"observations": obs[0], "next_observations": obs[1],
            "actions": rng.uniform(-1, 1, (u, b, ACT_DIM)).astype(np.float32),
            "rewards": rng.normal(size=(u, b)).astype(np.float32),
            "masks": (rng.uniform(size=(u, b)) > 0.1).astype(np.float32)}


def time_calls(update: Any, state: Any, batch: Any, rounds: int, calls: int, block: Any) -> dict[str, Any]:
    start = time.perf_counter()
    state, out = update(state, batch)
    block(out)
    first = time.perf_counter() - start
    per_call = []
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(calls):
            state, out = update(state, batch)
        block(out)
        per_call.append((time.perf_counter() - start) / calls)
    return {"first_call_s": first, "s_per_env_step": statistics.median(per_call), "rounds": per_call}


def ours_update(config: str, tiny: bool) -> tuple[Any, Any, Any]:
    """(update, agent, batch) of our learner at `config`: update(agent, batch) -> (agent, metrics)."""
    from rlpd_cli import agents

    cfg = config_for(config, tiny)
    return agents.update, agents.create_agent(cfg, OBS_DIM, ACT_DIM, seed=0), random_batch(cfg)


def official_update(config: str, tiny: bool, official: Path) -> tuple[Any, Any, Any, dict[str, str]]:
    """(update, learner, batch, versions) of the official learner at `config`, on the same random data as
    ours (its batch is the U minibatches as one [U·B] batch, which its update splits)."""
    import gymnasium
    import numpy as np
    from flax.core import freeze

    from benchmarks.parity import official_learner as ol

    off = ol.load_official(official)
    cfg = config_for(config, tiny)
    obs_space = gymnasium.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    act_space = gymnasium.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)
    with ol.frozen_params():
        learner = off.SACLearner.create(0, obs_space, act_space, **ol.create_kwargs(cfg))
    batch = freeze({k: v.reshape(-1, *v.shape[2:]) for k, v in random_batch(cfg).items()})  # [U·B, ...]

    def update(state: Any, b: Any) -> Any:
        return state.update(b, cfg.utd)

    return update, learner, batch, off.versions


def time_ours(config: str, tiny: bool, rounds: int, calls: int) -> dict[str, Any]:
    import jax

    update, agent, batch = ours_update(config, tiny)
    result = time_calls(update, agent, batch, rounds, calls, jax.block_until_ready)
    return {"learner": "ours", "config": config, **result}


def time_official(config: str, tiny: bool, rounds: int, calls: int, official: Path) -> dict[str, Any]:
    import jax

    update, learner, batch, versions = official_update(config, tiny, official)
    result = time_calls(update, learner, batch, rounds, calls, jax.block_until_ready)
    return {"learner": "official", "config": config, "official_versions": versions, **result}


def child(args: argparse.Namespace) -> int:
    """One learner's timing in this process (`--child LEARNER:CONFIG`): prints one JSON line."""
    from rlpd_cli.worker import configure_xla

    configure_xla()
    learner, config = args.child.split(":")
    if learner == "ours":
        record = time_ours(config, args.tiny, args.rounds, args.calls)
    else:
        record = time_official(config, args.tiny, args.rounds, args.calls, args.official)
    print(json.dumps(record))
    return 0


def run_child(args: argparse.Namespace, learner: str, config: str) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "benchmarks.speed.gpu_check", "--child", f"{learner}:{config}",
           "--rounds", str(args.rounds), "--calls", str(args.calls)]
    cmd += ["--tiny"] if args.tiny else []
    cmd += ["--official", str(args.official)] if args.official else []
    try:
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=args.part_timeout)
    except subprocess.TimeoutExpired:
        return {"learner": learner, "config": config, "error": f"timed out after {args.part_timeout} s"}
    if proc.returncode != 0:
        lines = (proc.stderr or proc.stdout).strip().splitlines()
        return {"learner": learner, "config": config, "error": lines[-1] if lines else f"exit {proc.returncode}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


class GpuSampler:
    """nvidia-smi's per-process GPU memory, sampled every second into a CSV while the suite runs."""

    def __init__(self, path: Path):
        self.path, self.stop, self.peak = path, threading.Event(), {}
        self.smi = shutil.which("nvidia-smi")
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def __enter__(self) -> GpuSampler:
        if self.smi:
            self.path.write_text("time,pid,used_memory_mib\n")
            self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=5)

    def _loop(self) -> None:
        while not self.stop.is_set():
            try:
                out = subprocess.run([self.smi, "--query-compute-apps=pid,used_memory", "--format=csv,noheader,nounits"],
                                     capture_output=True, text=True, timeout=10).stdout
            except (OSError, subprocess.SubprocessError):
                out = ""
            now = time.time()
            with self.path.open("a") as f:
                for line in filter(None, out.strip().splitlines()):
                    pid, used = (x.strip() for x in line.split(","))
                    f.write(f"{now:.1f},{pid},{used}\n")
                    if used.isdigit():
                        self.peak[pid] = max(self.peak.get(pid, 0), int(used))
            self.stop.wait(1.0)


def suite_yaml(tiny: bool) -> str:
    agent = dict(CONFIGS["locomotion"], **(TINY if tiny else {}))
    steps, start = (300, 100) if tiny else (6000, 2000)
    return "\n".join([
        "name: gpu-check",
        "description: the GPU check's paper-size suite (benchmarks/speed/gpu_check.py)",
        "seeds: 4",
        f"budget: {{steps: {steps}, start_training: {start}, eval_every: {steps // 2}, eval_episodes: 2, "
        f"log_every: {max(steps // 20, 10)}, checkpoint_every: {steps}}}",
        "agent: {preset: locomotion, " + ", ".join(f"{k}: {str(v).lower() if isinstance(v, bool) else v}"
                                                   for k, v in agent.items()) + "}",
        f"tasks: [{SUITE_TASK}]",
    ]) + "\n"


def run_suite(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    from rlpd_cli.results import find_run_dirs

    folder = out / "suite"
    folder.mkdir(parents=True, exist_ok=True)
    suite = folder / "gpu-check.yaml"
    suite.write_text(suite_yaml(args.tiny))
    cmd = [sys.executable, "-m", "rlpd_cli", "run", str(suite), "--out", str(folder / "results"), "--workers", "4"]
    start = time.perf_counter()
    with GpuSampler(out / "nvidia-smi.csv") as sampler:
        try:
            proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=args.part_timeout)
            rc, text = proc.returncode, proc.stdout + proc.stderr
        except subprocess.TimeoutExpired as exc:
            rc, text = 124, f"timed out after {args.part_timeout} s\n{exc.stdout or ''}"
    wall = time.perf_counter() - start
    (folder / "rlpd-run.log").write_text(text if isinstance(text, str) else text.decode())
    runs = []
    for run_dir in find_run_dirs(folder / "results"):
        status = run_dir.read_status()
        log = run_dir.path / "worker.log"
        log_text = log.read_text(errors="replace") if log.exists() else ""
        runs.append({"run": run_dir.path.name, "state": status.get("state"), "step": status.get("step"),
                     "steps_per_s": status.get("steps_per_s"), "peak_rss_mb": status.get("peak_rss_mb"),
                     "wall_time_s": status.get("wall_time_s"), "pid": status.get("pid"),
                     "out_of_memory": any(s in log_text for s in ("RESOURCE_EXHAUSTED", "out of memory", "OOM"))})
    gpu_peaks = sorted(sampler.peak.values())
    return {"exit_code": rc, "wall_s": wall, "runs": runs,
            "all_done": bool(runs) and all(r["state"] == "done" for r in runs),
            "any_out_of_memory": any(r["out_of_memory"] for r in runs),
            "gpu_memory_peak_mib_per_worker": gpu_peaks, "nvidia_smi": sampler.smi is not None}


def write_summary(out: Path, summary: dict[str, Any]) -> None:
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    lines = [f"# GPU check ({summary['host']})", "", f"backend: {summary['devices']['backend']}; devices: "
             + ", ".join(d["kind"] for d in summary["devices"]["devices"]), ""]
    if summary.get("skipped"):
        lines.append(summary["skipped"])
    for rec in summary.get("updates", []):
        if "error" in rec:
            lines.append(f"- update {rec['learner']} {rec['config']}: {rec['error']}")
        else:
            lines.append(f"- update {rec['learner']} {rec['config']}: {rec['s_per_env_step']:.4f} s per env step "
                         f"(first call {rec['first_call_s']:.1f} s)")
    for config, ratio in summary.get("ratios", {}).items():
        lines.append(f"- ours / official, {config}: {ratio:.2f}")
    suite = summary.get("suite")
    if suite:
        rates = [r["steps_per_s"] for r in suite["runs"] if r["steps_per_s"]]
        lines.append(f"- suite, 4 workers on one device: exit {suite['exit_code']}, {len(suite['runs'])} runs, all done: "
                     f"{suite['all_done']}, out of memory: {suite['any_out_of_memory']}, env steps/s per run: "
                     + (", ".join(f"{r:.1f}" for r in rates) or "none") + ", GPU MiB per worker: "
                     + (", ".join(map(str, suite["gpu_memory_peak_mib_per_worker"])) or "not sampled"))
    (out / "summary.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("gpu-check"), help="folder for everything it writes")
    parser.add_argument("--official", type=Path, help="a clone of github.com/ikostrikov/rlpd, to time its update too")
    parser.add_argument("--allow-cpu", action="store_true", help="run every part without a GPU (to test the script)")
    parser.add_argument("--tiny", action="store_true", help="tiny networks, batches and suite (the test's size)")
    parser.add_argument("--rounds", type=int, default=5, help="timed rounds per learner (default 5)")
    parser.add_argument("--calls", type=int, default=10, help="update calls per round (default 10)")
    parser.add_argument("--configs", default="locomotion,antmaze", help="update configs to time")
    parser.add_argument("--skip-suite", action="store_true", help="leave out part 3")
    parser.add_argument("--part-timeout", type=int, default=240, help="seconds each part may take (default 240)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return child(args)

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # this process only looks at the devices
    info = devices()
    (out / "devices.json").write_text(json.dumps(info, indent=1))
    summary: dict[str, Any] = {"host": platform.node(), "devices": info, "updates": [], "ratios": {}}
    print(f"1. devices: backend {info['backend']}, " + ", ".join(d["kind"] for d in info["devices"]))
    if info["backend"] != "gpu" and not args.allow_cpu:
        summary["skipped"] = (f"no GPU: JAX's backend is {info['backend']}, so parts 2 and 3 (the update on the GPU, "
                              "4 workers on one GPU) are skipped; --allow-cpu runs them here anyway")
        print(summary["skipped"])
        write_summary(out, summary)
        print(json.dumps(summary))
        return 0
    learners = ["ours"] + (["official"] if args.official else [])
    for config in args.configs.split(","):
        for learner in learners:
            rec = run_child(args, learner, config)
            (out / f"update-{learner}-{config}.json").write_text(json.dumps(rec, indent=1))
            summary["updates"].append(rec)
            said = rec.get("error") or f"{rec['s_per_env_step']:.4f} s per env step, first call {rec['first_call_s']:.1f} s"
            print(f"2. update {learner} {config}: {said}")
        timed = {r["learner"]: r for r in summary["updates"] if r["config"] == config and "error" not in r}
        if {"ours", "official"} <= timed.keys():
            summary["ratios"][config] = timed["ours"]["s_per_env_step"] / timed["official"]["s_per_env_step"]
            print(f"   ours / official, {config}: {summary['ratios'][config]:.2f}")
    if not args.skip_suite:
        suite = run_suite(args, out)
        (out / "suite.json").write_text(json.dumps(suite, indent=1))
        summary["suite"] = suite
        print(f"3. suite, 4 workers: exit {suite['exit_code']}, all done {suite['all_done']}, "
              f"out of memory {suite['any_out_of_memory']}, GPU MiB per worker {suite['gpu_memory_peak_mib_per_worker']}")
    write_summary(out, summary)
    print(f"4. everything is in {out}")
    print(json.dumps(summary))
    ok = all("error" not in r or r["learner"] == "official" for r in summary["updates"])
    return 0 if ok and (args.skip_suite or summary["suite"]["all_done"]) else 1


if __name__ == "__main__":
    sys.exit(main())
