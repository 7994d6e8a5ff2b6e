"""RLPD vs Online vs BC vs DrQ-v2 from pixels, per seed and aggregated, from a kept record plus any run dirs (docs/results/pixels.md).

The pixel suite's runs take most of an hour each on a CPU, so they are spread over sessions and machines, and a
run dir does not outlive the machine it ran on. `benchmarks/results/pixels_scores.csv` is the record: one row per
(variant, seed, evaluation step) with its normalized score, the machine and the date. This script merges that
record with the evaluations of the suite's task in every run dir under the roots given, read the way `rlpd report`
reads them (a run dir replaces all the record's rows of its variant and seed once it has evaluated as far, so a
seed's curve is one run's), then prints, per evaluation step, every seed's score, the IQM with its 95 %
stratified-bootstrap CI and P(RLPD > Online), P(RLPD > DrQ-v2) with their CIs (the report's own estimators,
`rlpd_cli/report/stats.py`),
and optionally plots the per-seed curves (`--plot`) or the report's own learning-curve figure of those scores
(`--curves`: the rows written as run dirs in a temporary folder and drawn by `rlpd report`'s plotter):

    rlpd run suites/pixels.yaml --out OUT              # or a part of it: --seeds 3-4 --variants online
    python -m benchmarks.analysis.pixel_seeds OUT [--save --machine "$(lscpu | grep 'Model name')"] [--plot PNG]
    python -m benchmarks.analysis.pixel_seeds --curves docs/img/pixels_curves.png     # from the record alone

`--save` writes the merged rows back to the record, so the next session's table starts from them. BC's steps are
gradient steps; RLPD's and Online's are env steps (5 updates each at the suite's UTD 5), DrQ-v2's too (one update
every 2 env steps, as its authors run it; `suites/pixels-baselines.yaml` runs it beside the other three).
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from pathlib import Path

import pandas as pd

RECORD = Path(__file__).resolve().parents[1] / "results" / "pixels_scores.csv"
COLUMNS = ["variant", "seed", "step", "score", "machine", "date"]
VARIANTS = ("rlpd", "online", "bc", "drqv2")
LABELS = {"rlpd": "RLPD", "online": "Online", "bc": "BC", "drqv2": "DrQ-v2"}  # names in the table and figure
VERSUS = ("online", "drqv2")  # P(RLPD > each) where both have seeds
TASK = "dmc-cartpole-swingup-expert-gen"  # the suite's task; the record holds this task only


def run_rows(roots: list[Path], machine: str, task: str = TASK) -> pd.DataFrame:
    """Every evaluation (step 0 included) of the pixel task's runs under the roots, as record rows.

    Read with the report's own collector (`rlpd_cli.report.collect`), so the same runs count as in `rlpd report`:
    failed and diverged runs and superseded configs are left out (its warnings are printed), runs still in
    progress count with the evaluations they have. A row's date is its run's last status update.
    """
    from benchmarks.analysis.seed_curves import collected  # collect each root, print its warnings

    frames = []
    for got in collected(roots, "pixel_seeds.py"):
        evals = got.evals[got.evals["task"] == task] if not got.evals.empty else got.evals
        if evals.empty:
            continue
        updated = got.runs.drop_duplicates("run_id").set_index("run_id")["updated_at"]
        days = evals["run_id"].map(updated).map(lambda t: dt.datetime.fromtimestamp(t, dt.UTC).date().isoformat())
        frames.append(pd.DataFrame({"variant": evals["variant"].astype(str), "seed": evals["seed"].astype(int),
                                    "step": evals["step"].astype(int), "score": evals["score"].astype(float).round(1),
                                    "machine": machine, "date": days}))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=COLUMNS)


def merge(record: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """The record with each (variant, seed) that a run dir has evaluated at least as far replaced by that run.

    A seed's curve always comes from one run: a rerun that has not yet reached the record's last step for that
    seed leaves the record's rows as they are (and says so), instead of mixing two runs' evaluations in one curve.
    """
    kept, taken = record, []
    reach = record.groupby(["variant", "seed"])["step"].max().to_dict() if not record.empty else {}
    for (variant, seed), one in runs.groupby(["variant", "seed"]):
        if one["step"].max() >= reach.get((variant, seed), -1):
            kept = kept[(kept["variant"] != variant) | (kept["seed"] != seed)]
            taken.append(one)
        else:
            print(f"note: {variant} seed {seed} in the run dirs stops at step {one['step'].max()}, the record's "
                  f"reaches {reach[(variant, seed)]}: the record's rows are kept", file=sys.stderr)
    parts = [k for k in (kept, *taken) if not k.empty]
    both = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=COLUMNS)
    return both.sort_values(["variant", "seed", "step"], key=_variant_order).reset_index(drop=True)


def _variant_order(col: pd.Series) -> pd.Series:
    return col.map({v: i for i, v in enumerate(VARIANTS)}).fillna(len(VARIANTS)) if col.name == "variant" else col


def table(scores: pd.DataFrame, reps: int = 2000) -> list[dict]:
    """Per evaluation step (> 0): per-variant seed scores, IQM [CI], and P(RLPD > X) [CI] for X in VERSUS
    (key p_rlpd_gt_X)."""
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
        for other in VERSUS:
            if "rlpd" in per and other in per and (per["rlpd"].size > 1 or per[other].size > 1):
                row[f"p_rlpd_gt_{other}"] = poi_ci([per["rlpd"]], [per[other]], reps=reps)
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
        for other in VERSUS:
            if f"p_rlpd_gt_{other}" in row:
                p = row[f"p_rlpd_gt_{other}"]
                print(f"  P(RLPD > {LABELS[other]}) = {p.point:.2f} [{p.lo:.2f}, {p.hi:.2f}]")


def plot(scores: pd.DataFrame, rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"rlpd": "tab:blue", "online": "tab:orange", "bc": "tab:green", "drqv2": "tab:red"}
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


def report_curves(scores: pd.DataFrame, path: Path) -> None:
    """The merged scores drawn as `rlpd report` draws a suite's runs: one run dir per (variant, seed) with its
    evaluations, written through rlpd_cli.results into a temporary folder, then the report's curves_tasks figure."""
    import shutil
    import tempfile

    from rlpd_cli import specs
    from rlpd_cli.report import build_report
    from rlpd_cli.results import RunDir, run_dir_for

    with tempfile.TemporaryDirectory() as tmp:
        for (variant, seed), one in scores.sort_values("step").groupby(["variant", "seed"]):
            spec = specs.RunSpec(suite="pixels", task=specs.TaskEntry(name=TASK), variant=str(variant),
                                 seed=int(seed), agent=specs.AgentConfig(), label=LABELS.get(str(variant)),
                                 budget=specs.Budget(steps=int(one["step"].max())))
            run = RunDir(run_dir_for(Path(tmp), spec))
            run.write_spec(spec)
            log = run.eval_log()
            for step, score in zip(one["step"], one["score"], strict=True):
                log.append({"step": int(step), "normalized_score": float(score), "episode_return": 10 * float(score)})
            run.update_status(state="done", step=int(one["step"].max()))
        result = build_report(Path(tmp), Path(tmp) / "report", formats=("png",))
        figure = next(f for f in result.files if f.name == "curves_tasks.png")
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(figure, path)
    print(f"wrote {path}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("roots", nargs="*", type=Path,
                        help="results roots of `rlpd run suites/pixels.yaml` or `suites/pixels-baselines.yaml`")
    parser.add_argument("--record", type=Path, default=RECORD)
    parser.add_argument("--machine", default="unrecorded", help="what `lscpu` calls the CPU the roots ran on")
    parser.add_argument("--save", action="store_true", help="write the merged rows back to --record")
    parser.add_argument("--plot", type=Path, help="per-seed curves and each variant's IQM")
    parser.add_argument("--curves", type=Path, help="the report's learning-curve figure of the merged scores")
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
    if args.curves:
        report_curves(scores, args.curves)


if __name__ == "__main__":
    main()
