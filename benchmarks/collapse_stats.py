"""Per seed: when a run first solved the task, how far it fell afterwards, and where it ended (issue 10).

    python benchmarks/collapse_stats.py results/quickstart [--solved 90] [--budget 8000]

Reads eval.csv of every finished run below the directory (through `rlpd_cli.results`) and prints, per task
and variant, one line per seed: the first evaluation step at or above --solved, the lowest score after it
("dip"), the final score, and the robustness counts of issue 10: seeds ending >= 80, seeds that reached
--solved and ended < 50. --budget reads each curve only up to that step, as if the suite had stopped there
(a run's first N steps do not depend on its budget).
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rlpd_cli.results import EVAL_CSV, find_run_dirs  # noqa: E402


def curve(path: Path, budget: int | None) -> list[tuple[int, float]]:
    with path.open(newline="") as f:
        rows = [(int(float(r["step"])), float(r["normalized_score"])) for r in csv.DictReader(f)]
    return [(s, v) for s, v in rows if budget is None or s <= budget]


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results")
    parser.add_argument("--solved", type=float, default=90.0)
    parser.add_argument("--budget", type=int, default=None)
    args = parser.parse_args(argv)
    groups: dict[tuple[str, str], list[tuple[int, list[tuple[int, float]]]]] = defaultdict(list)
    for rd in find_run_dirs(Path(args.results)):
        if not rd.is_done():
            continue
        spec = rd.read_spec()
        groups[(spec.task.name, spec.variant)].append((spec.seed, curve(rd.path / EVAL_CSV, args.budget)))
    out = {}
    for (task, variant), seeds in sorted(groups.items()):
        print(f"{task} / {variant}  ({len(seeds)} seeds{f', read up to step {args.budget}' if args.budget else ''})")
        ends_80 = fell = reached = 0
        for seed, points in sorted(seeds):
            first = next((i for i, (_, v) in enumerate(points) if v >= args.solved), None)
            final = points[-1][1]
            dip = min(v for _, v in points[first:]) if first is not None else float("nan")
            reached += first is not None
            ends_80 += final >= 80
            fell += first is not None and final < 50
            print(f"  seed {seed:>2}: solved at {points[first][0] if first is not None else '-':>5}  "
                  f"lowest after {dip:5.0f}  final {final:5.0f}   "
                  + " ".join(f"{v:.0f}" for _, v in points))
        print(f"  -> final >= 80 in {ends_80}/{len(seeds)}; reached {args.solved:g} in {reached}/{len(seeds)}, "
              f"of which ended < 50: {fell}")
        out[f"{task}/{variant}"] = {"seeds": len(seeds), "final_ge_80": ends_80, "reached": reached, "fell": fell}
    return out


if __name__ == "__main__":
    main()
