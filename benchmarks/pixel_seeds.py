"""RLPD vs Online vs BC from pixels, per seed and aggregated, from a kept record plus any run dirs (results section 7c).

The pixel suite's runs take most of an hour each on a CPU, so they are spread over sessions and machines, and a
run dir does not outlive the machine it ran on. `benchmarks/results/pixels_scores.csv` is the record: one row per
(variant, seed, evaluation step) with its normalized score, the machine and the date. This script merges that
record with the eval.csv of every run dir under the roots given (a run dir's rows replace the record's for the
same variant, seed and step), then prints, per evaluation step, every seed's score, the IQM with its 95 %
stratified-bootstrap CI and P(RLPD > Online) with its CI (the report's own estimators,
`rlpd_cli/report/stats.py`), and optionally plots the per-seed curves:

    rlpd run suites/pixels.yaml --out OUT
    python benchmarks/pixel_seeds.py OUT [--save --machine "$(lscpu | grep 'Model name')"] [--plot PNG]

`--save` writes the merged rows back to the record, so the next session's table starts from them. BC's steps are
gradient steps; RLPD's and Online's are env steps (5 updates each at the suite's UTD 5).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
from pathlib import Path

import pandas as pd

RECORD = Path(__file__).resolve().parent / "results" / "pixels_scores.csv"
COLUMNS = ["variant", "seed", "step", "score", "machine", "date"]
VARIANTS = ("rlpd", "online", "bc")


def run_rows(roots: list[Path], machine: str) -> pd.DataFrame:
    """Every evaluation of every run dir under the roots (step 0 included), as record rows."""
    from rlpd_cli.results import find_run_dirs

    rows = []
    for root in roots:
        for run in find_run_dirs(root):
            spec = json.loads((run.path / "run.json").read_text())
            evals = run.path / "eval.csv"
            if not evals.exists():
                continue
            day = dt.date.fromtimestamp(evals.stat().st_mtime).isoformat()
            for step, score in pd.read_csv(evals)[["step", "normalized_score"]].itertuples(index=False):
                rows.append((spec["variant"], int(spec["seed"]), int(step), round(float(score), 1), machine, day))
    return pd.DataFrame(rows, columns=COLUMNS)


def merge(record: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    both = pd.concat([record, runs], ignore_index=True)
    both = both.drop_duplicates(["variant", "seed", "step"], keep="last")
    return both.sort_values(["variant", "seed", "step"], key=_variant_order).reset_index(drop=True)


def _variant_order(col: pd.Series) -> pd.Series:
    return col.map({v: i for i, v in enumerate(VARIANTS)}).fillna(len(VARIANTS)) if col.name == "variant" else col


def table(scores: pd.DataFrame, reps: int = 2000) -> list[dict]:
    """Per evaluation step (> 0): per-variant seed scores, IQM [CI], and P(RLPD > Online) [CI]."""
    from rlpd_cli.report.stats import bootstrap_ci, poi_ci

    out = []
    for step in sorted(s for s in scores["step"].unique() if s > 0):
        at = scores[scores["step"] == step]
        row: dict = {"step": int(step)}
        per = {}
        for variant in VARIANTS:
            x = at[at["variant"] == variant].sort_values("seed")
            if x.empty:
                continue
            per[variant] = x["score"].to_numpy(float)
            row[variant] = {"seeds": x["seed"].tolist(), "scores": per[variant].tolist(),
                            "iqm": bootstrap_ci([per[variant]], reps=reps)}
        if "rlpd" in per and "online" in per and (per["rlpd"].size > 1 or per["online"].size > 1):
            row["p_rlpd_gt_online"] = poi_ci([per["rlpd"]], [per["online"]], reps=reps)
        out.append(row)
    return out


def _fmt(iv) -> str:
    return f"{iv.point:.1f} [{iv.lo:.1f}, {iv.hi:.1f}]" if iv.has_ci else f"{iv.point:.1f}"


def print_table(rows: list[dict]) -> None:
    for row in rows:
        print(f"step {row['step']}")
        for variant in VARIANTS:
            if variant in row:
                v = row[variant]
                seeds = " · ".join(f"s{s} {x:.1f}" for s, x in zip(v["seeds"], v["scores"], strict=True))
                print(f"  {variant:<7} n={len(v['scores'])}  IQM {_fmt(v['iqm'])}   {seeds}")
        if "p_rlpd_gt_online" in row:
            p = row["p_rlpd_gt_online"]
            print(f"  P(RLPD > Online) = {p.point:.2f} [{p.lo:.2f}, {p.hi:.2f}]")


def plot(scores: pd.DataFrame, rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"rlpd": "tab:blue", "online": "tab:orange", "bc": "tab:green"}
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for variant in VARIANTS:
        runs = scores[(scores["variant"] == variant) & (scores["step"] > 0)]
        for _, one in runs.groupby("seed"):
            ax.plot(one["step"], one["score"], color=colors[variant], alpha=0.3, lw=1, marker=".")
        steps = [r["step"] for r in rows if variant in r]
        iqm = [r[variant]["iqm"] for r in rows if variant in r]
        if steps:
            n = "/".join(str(iv.n) for iv in iqm)
            label = f"{variant} IQM (seeds per point: {n})" + (", x = gradient steps" if variant == "bc" else "")
            ax.plot(steps, [iv.point for iv in iqm], color=colors[variant], lw=2.5, label=label)
    ax.set_xlabel("env steps (BC: gradient steps)")
    ax.set_ylabel("score (return / 10)")
    ax.set_title("cartpole-swingup from 64x64 pixels, expert data (85.2)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("roots", nargs="*", type=Path, help="results roots of `rlpd run suites/pixels.yaml`")
    parser.add_argument("--record", type=Path, default=RECORD)
    parser.add_argument("--machine", default="unrecorded", help="what `lscpu` calls the CPU the roots ran on")
    parser.add_argument("--save", action="store_true", help="write the merged rows back to --record")
    parser.add_argument("--plot", type=Path)
    args = parser.parse_args(argv)
    record = pd.read_csv(args.record) if args.record.exists() else pd.DataFrame(columns=COLUMNS)
    scores = merge(record, run_rows(args.roots, args.machine))
    rows = table(scores)
    print_table(rows)
    if args.save:
        scores[COLUMNS].to_csv(args.record, index=False)
        print(f"wrote {args.record} ({len(scores)} rows)")
    if args.plot:
        plot(scores, rows, args.plot)


if __name__ == "__main__":
    main()
