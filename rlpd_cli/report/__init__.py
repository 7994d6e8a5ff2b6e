"""`rlpd report`: run directories -> tidy data, summary tables and figures.

    collect.py   run dirs -> one tidy DataFrame (which runs count, and why)
    curves.py    seeds aligned on evaluation steps, task and domain curves
    stats.py     IQM, median, mean, optimality gap, stratified bootstrap, PoI, performance profiles
    stability.py per seed: best, final, last-3, fell back (after solving); one definition for report and verdict
    verdict.py   `rlpd run`'s verdict: per task, each variant's final-score IQM and CI, and whether the best is ahead
    summary.py   the summary table (per task, per domain, all tasks)
    tables.py    summary.csv / .md / .tex and the terminal table
    plots.py     curves, ablation panels, aggregate intervals, profiles, PoI, Q-values
    html.py      index.html: the whole report in one self-contained page; links to the last videos
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
from rich.console import Console

from rlpd_cli.errors import RlpdError, storage_faults
from rlpd_cli.report import html, tables
from rlpd_cli.report.collect import collect
from rlpd_cli.report.stability import FELL, LAST, SOLVED
from rlpd_cli.report.summary import Scores, summarize

FORMATS = ("png", "svg", "pdf")


@dataclass
class ReportResult:
    out: Path
    files: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    data: pd.DataFrame = field(default_factory=pd.DataFrame)      # tidy: one row per evaluation of a run
    summary: pd.DataFrame = field(default_factory=pd.DataFrame)   # what summary.csv holds
    factors: list[str] = field(default_factory=list)              # factor columns found in run.json files
    ref: str | None = None                                        # the reference variant used (None: none found)


def build_report(results_dir: Path, out: Path | None = None, formats: Sequence[str] = ("png",),
                 reference: str = "rlpd", console: Console | None = None, threshold: float = 50.0,
                 include_diverged: bool = False, seed: int = 0,
                 labels: dict[str, str] | None = None) -> ReportResult:
    """Collect every run dir below results_dir and write summary tables and figures to out.

    out defaults to results_dir/report. Raises RlpdError for a missing or empty results_dir or an
    unknown format; everything else that is wrong with the input becomes a warning in the result.
    `labels` (variant -> name in figures) wins over the variants' own `label:` recorded in run.json.
    """
    results_dir = Path(results_dir)
    formats = _check_formats(formats)
    collected = collect(results_dir, include_diverged=include_diverged)
    final = Path(out) if out is not None else results_dir / "report"
    # Every file is written into a sibling staging folder first and moved into `final` only when all are
    # written: a full disk or a read-only --out leaves the previous report as it was (StorageError).
    staging = final.parent / f".{final.name}.writing-{os.getpid()}"
    try:
        with storage_faults(final, "writing the report"):
            final.mkdir(parents=True, exist_ok=True)
            shutil.rmtree(staging, ignore_errors=True)
            staging.mkdir()
            result = _write_report(collected, results_dir, staging, formats, reference, threshold, seed, labels)
            result.files = _publish(staging, final, result.files)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    result.out = final
    if console is not None:
        tables.print_report(console, result.summary, result.ref, result.files, result.warnings)
    return result


def _publish(staging: Path, final: Path, files: list[Path]) -> list[Path]:
    """Move every file written under `staging` to the same place under `final` (each move a rename)."""
    for path in sorted(p for p in staging.rglob("*") if p.is_file()):
        target = final / path.relative_to(staging)
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(path, target)
    return [final / Path(f).relative_to(staging) if Path(f).is_relative_to(staging) else Path(f) for f in files]


def _write_report(collected, results_dir: Path, out: Path, formats: tuple[str, ...], reference: str,
                  threshold: float, seed: int, labels: dict[str, str] | None) -> ReportResult:
    result = ReportResult(out=out, warnings=list(collected.warnings), data=collected.evals,
                          factors=collected.factors)
    scores = Scores.build(collected)
    ref: str | None = reference
    if reference not in scores.variants:
        if scores.variants:
            result.warnings.append(f"reference variant {reference!r} not among the runs "
                                   f"({', '.join(scores.variants)}): no probability of improvement; "
                                   "pick one with --reference")
        ref = None
    singles = sorted({f"{t}/{v}" for (t, v), runs in scores.runs.items() if len(runs) == 1})
    if singles:
        result.warnings.append(f"one seed only (no CI) for: {', '.join(singles[:10])}"
                               + (f" and {len(singles) - 10} more" if len(singles) > 10 else ""))
    result.summary = summarize(scores, ref, threshold=threshold, seed=seed)

    files = [tables.write_csv(result.summary, out / "summary.csv")]
    display = tables.display_frame(result.summary, ref, threshold)
    notes = _notes(result.summary, ref, threshold)
    videos = html.latest_videos(collected.runs, results_dir)
    md = tables.write_markdown(display, notes + [f"warning: {w}" for w in result.warnings], out / "summary.md")
    with md.open("a") as f:
        f.write(html.video_markdown(videos, out))
    files.append(md)
    files.append(tables.write_latex(display, result.summary["scope"], " ".join(notes), out / "summary.tex"))
    files.append(_write_tidy(result.data, out / "data.csv"))
    resources = tables.resources_frame(collected.runs)
    files += tables.write_resources(resources, out)
    names = {**collected.labels, **(labels or {})}
    # here, not at the top: matplotlib's import (~0.5 s) is paid by the report, never by `rlpd run`'s verdict
    # (report.verdict), which every launcher prints
    from rlpd_cli.report.plots import Plotter

    files += Plotter(scores, out, formats, ref, seed=seed, labels=names).all(collected.factors)
    files.append(html.write_html(out / "index.html", display, notes, result.warnings, files, resources, videos,
                                 title=f"RLPD report: {results_dir.resolve().name}"))
    result.files = files
    result.ref = ref
    return result


def _check_formats(formats: Sequence[str]) -> tuple[str, ...]:
    if isinstance(formats, str):
        formats = [f for f in formats.split(",") if f.strip()]
    cleaned = tuple(dict.fromkeys(f.strip().lower().lstrip(".") for f in formats))
    bad = [f for f in cleaned if f not in FORMATS]
    if bad or not cleaned:
        raise RlpdError(f"unknown figure format(s): {', '.join(bad) or '(none)'}",
                        hint=f"use a comma-separated subset of {','.join(FORMATS)}")
    return cleaned


def _notes(summary: pd.DataFrame, ref: str | None, threshold: float) -> list[str]:
    notes = ["Final score: each run's last evaluation (normalized score, %); mean ± sample std over seeds.",
             "IQM: 25% trimmed mean with a 95% stratified-bootstrap percentile CI (2000 resamples).",
             "@25/50/100%: seed-mean score at that fraction of the task's common step budget (budget column).",
             f"Steps to {threshold:g}: first evaluation step at which the seed-mean curve reaches {threshold:g} "
             "(env steps; 0 for a run that reached it in offline pre-training, logged at negative steps)."]
    if ref is not None:
        notes.append(f"P(> {ref}): probability that a run of the variant beats a run of {ref} (ties 1/2), "
                     "averaged over tasks.")
    notes += [f"Stability, on the online phase (steps ≥ 0; offline pre-training never counts as a best): "
              f"last-3 IQM: IQM over seeds of each seed's mean over its last {LAST} evaluations; "
              f"fell back: seeds that fell ≥ {FELL:g} points below their best score so far (count of seeds, "
              f"then share); final − best: mean over seeds of the last evaluation minus the best; "
              f"solved (≥ {SOLVED:g}): seeds that reached {SOLVED:g}, and how many of them then fell back. "
              "CIs: 95% stratified bootstrap over seeds. Definitions: docs/report.md."]
    if (summary["running"] > 0).any():
        notes.append("Runs still in progress count with their latest evaluation; a fall already seen counts in "
                     "'fell back', while final − best and last-3 IQM can still change.")
    return notes


def _write_tidy(data: pd.DataFrame, path: Path) -> Path:
    data.drop(columns=["run_id_key"], errors="ignore").to_csv(path, index=False, float_format="%.6g")
    return path


__all__ = ["FORMATS", "ReportResult", "build_report"]
