"""Our paper-size update against the official RLPD learner's, in one process, interleaved: seconds per env step.

    python -m benchmarks.speed.official_ab --official PATH                   # locomotion and antmaze
    python -m benchmarks.speed.official_ab --official PATH --configs locomotion --rounds 12 --json
    python -m benchmarks.speed.official_ab --official PATH --xla-flags ''    # both at XLA's default flags

PATH is a clone of github.com/ikostrikov/rlpd (its imports need tensorflow-probability's JAX substrate:
`pip install --pre tfp-nightly`; benchmarks/parity/official_learner.py). Both learners are built on the same
random data at the paper's settings (Table 1 with Table 2's locomotion or antmaze row: E 10, 2 or 3 × 256
LayerNorm critics, batch 256, UTD 20; HalfCheetah's 17-dimensional observations and 6 actions), each jitted
update is called until it stops compiling (the official one compiles again on its next few calls: its state's
pytree types change after the first calls), then the two are timed in alternating rounds (ours, official, official,
ours, ...) so that the load from other processes and this VM's drifting speed hit both alike. Printed per
config: the median seconds per env step of each, their ratio (ours / official; below 1: ours is faster), the
median of the per-round ratios, and the same-run matmul ceiling (benchmarks/speed/learner_throughput.py): the
time our update's matmul FLOPs would take at the speed of a jitted batched matmul of the ensemble's hidden
layer, timed in the same rounds, as a fraction of the official learner's time.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

import jax

from benchmarks.speed import (
    gpu_check,
    learner_throughput,
    xla_env,  # sets XLA_FLAGS before JAX's backend starts: nothing above starts it
)


def _timed(update: Any, state: Any, batch: Any, calls: int) -> tuple[Any, float]:
    start = time.perf_counter()
    for _ in range(calls):
        state, out = update(state, batch)
    jax.block_until_ready(out)
    return state, (time.perf_counter() - start) / calls


def _warm(update: Any, state: Any, batch: Any, most: int = 10) -> tuple[Any, list[float]]:
    """Calls, each timed, until one takes under a quarter of the first (the compiling) call: it compiled nothing."""
    seconds: list[float] = []
    while len(seconds) < most and (len(seconds) < 2 or seconds[-1] > seconds[0] / 4):
        state, s = _timed(update, state, batch, 1)
        seconds.append(round(s, 3))
    return state, seconds


def compare(config: str, official: Path, rounds: int, calls: int, tiny: bool = False) -> dict[str, Any]:
    ours_fn, ours, ours_batch = gpu_check.ours_update(config, tiny)
    off_fn, off, off_batch, versions = gpu_check.official_update(config, tiny, official)
    ours, ours_first = _warm(ours_fn, ours, ours_batch)
    off, off_first = _warm(off_fn, off, off_batch)
    ceiling_run, ceiling_flops = learner_throughput.ceiling_fn()
    flops = learner_throughput.update_flops(gpu_check.config_for(config, tiny), gpu_check.OBS_DIM, gpu_check.ACT_DIM)
    times: dict[str, list[float]] = {"ours": [], "official": []}
    ceilings: list[float] = []
    load = [os.getloadavg()[0]]
    for r in range(rounds):
        for name in (("ours", "official") if r % 2 == 0 else ("official", "ours")):
            if name == "ours":
                ours, s = _timed(ours_fn, ours, ours_batch, calls)
            else:
                off, s = _timed(off_fn, off, off_batch, calls)
            times[name].append(s)
        ceilings.append(learner_throughput.time_ceiling(ceiling_run, ceiling_flops, seconds=0.2))
    load.append(os.getloadavg()[0])
    mine, theirs = statistics.median(times["ours"]), statistics.median(times["official"])
    ceiling = statistics.median(ceilings)
    at_ceiling = flops / 1e9 / ceiling
    per_round = [o / f for o, f in zip(times["ours"], times["official"], strict=True)]
    return {"config": config, "ours_s_per_env_step": round(mine, 6), "official_s_per_env_step": round(theirs, 6),
            "ours_over_official": round(mine / theirs, 3),
            "median_per_round_ratio": round(statistics.median(per_round), 3),
            "ours_first_calls_s": ours_first, "official_first_calls_s": off_first,
            "ceiling_gflops_per_s": round(ceiling, 1), "ours_flops_at_ceiling_s": round(at_ceiling, 6),
            "ceiling_over_official": round(at_ceiling / theirs, 3), "rounds": rounds, "calls_per_round": calls,
            "official_versions": versions, "load_avg_1m": [round(x, 2) for x in load]}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--official", type=Path, required=True, help="a clone of github.com/ikostrikov/rlpd")
    parser.add_argument("--configs", nargs="+", choices=sorted(gpu_check.CONFIGS), default=["locomotion", "antmaze"])
    parser.add_argument("--rounds", type=int, default=8, help="alternating rounds (each: ours then official, or reversed)")
    parser.add_argument("--calls", type=int, default=2, help="updates per learner per round")
    parser.add_argument("--tiny", action="store_true", help="tiny networks and batches (the test's size)")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    parser.add_argument("--xla-flags", default=None,
                        help="XLA_FLAGS for both (default: rlpd's CPU flags; '' for XLA's defaults, as the official "
                             "learner's users run it)")
    args = parser.parse_args(argv)
    result: dict[str, Any] = {**xla_env.machine_record(), "configs": []}
    for config in args.configs:
        row = compare(config, args.official, args.rounds, args.calls, args.tiny)
        result["configs"].append(row)
        if not args.json:
            print(f"{config:<11} ours {row['ours_s_per_env_step']:.4f} s/env step, official "
                  f"{row['official_s_per_env_step']:.4f}: ours/official {row['ours_over_official']:.2f} (per-round "
                  f"median {row['median_per_round_ratio']:.2f}); our matmuls at the same-run ceiling "
                  f"({row['ceiling_gflops_per_s']:.0f} GFLOP/s) {row['ours_flops_at_ceiling_s']:.4f} s = "
                  f"{row['ceiling_over_official']:.2f} of official; first calls ours {row['ours_first_calls_s']}, "
                  f"official {row['official_first_calls_s']}; load {row['load_avg_1m']}", flush=True)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"machine: {result['cpu']} ({result['cpus']} CPUs), jax {result['jax']}, XLA_FLAGS {result['xla_flags']}")
    return result


if __name__ == "__main__":
    main()
