"""The summary as summary.csv (raw numbers), summary.md, summary.tex (booktabs) and a rich terminal table."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
from rich.console import Console
from rich.markup import escape
from rich.table import Table
from rich.text import Text

from rlpd_cli.output import show
from rlpd_cli.report.stability import SOLVED
from rlpd_cli.report.summary import BUDGETS

LAST3, FELL_BACK, GAP = "last-3 IQM [95% CI]", "fell back [95% CI]", "final − best [95% CI]"


def fmt_steps(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    for div, suffix in ((1e6, "M"), (1e3, "k")):
        if abs(x) >= div:
            return f"{x / div:.3g}{suffix}"
    return f"{x:.0f}"


def _num(x: float, digits: int = 1) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _seeds(row: pd.Series) -> str:
    extra = []
    if row["running"]:
        extra.append(f"{row['running']} running")
    if row["excluded"]:
        extra.append(f"{row['excluded']} excluded")
    tasks = f" / {row['n_tasks']} task{'s' * (row['n_tasks'] != 1)}" if row["scope"] != "task" else ""
    return f"{row['n']}{tasks}" + (f" ({', '.join(extra)})" if extra else "")


def _mean_std(row: pd.Series, pm: str = "±") -> str:
    if not math.isfinite(row["final_std"]):
        return f"{_num(row['final_mean'])} (n=1)" if row["n"] == 1 else _num(row["final_mean"])
    return f"{_num(row['final_mean'])} {pm} {_num(row['final_std'])}"


def _iqm(row: pd.Series) -> str:
    if row["n"] == 0:
        return "– (no usable run)"
    if not math.isfinite(row["iqm_lo"]):
        return f"{_num(row['iqm'])} (n={row['n']}, no CI)"
    return f"{_num(row['iqm'])} [{_num(row['iqm_lo'])}, {_num(row['iqm_hi'])}]"


def _point_ci(row: pd.Series, key: str, fmt=_num) -> str:
    """`row[key]` with its CI (`key_lo`, `key_hi`): "x [lo, hi]", "x (no CI)" or "–" when there is no value."""
    if not math.isfinite(row[key]):
        return "–"
    if not math.isfinite(row[f"{key}_lo"]):
        return f"{fmt(row[key])} (no CI)"
    return f"{fmt(row[key])} [{fmt(row[f'{key}_lo'])}, {fmt(row[f'{key}_hi'])}]"


def _share(value: float) -> str:
    return f"{value:.2f}"


def _last3(row: pd.Series) -> str:
    return _point_ci(row, "last3_iqm")


def _fell_back(row: pd.Series) -> str:
    """"2 of 10: 0.20 [0.00, 0.50]": seeds that fell >= 50 points below their best so far, share and CI."""
    if not math.isfinite(row["fell_back"]):
        return "–"
    count = f"{int(row['n_fell_back'])} of {int(row['n_online'])}"
    if not math.isfinite(row["fell_back_lo"]):
        return f"{count} (no CI)"
    return f"{count}: {_point_ci(row, 'fell_back', _share)}"


def _gap(row: pd.Series) -> str:
    return _point_ci(row, "final_minus_best")


def _solved(row: pd.Series) -> str:
    """"8 of 10, 2 fell back": seeds that reached the solve score, and how many of those fell back after."""
    if not math.isfinite(row["n_solved"]) or not row["n_online"]:
        return "–"
    after = int(row["n_fell_back_after_solving"])
    return f"{int(row['n_solved'])} of {int(row['n_online'])}" + (f", {after} fell back" if after else "")


def _poi(row: pd.Series) -> str:
    return _point_ci(row, "poi", _share)


def display_frame(summary: pd.DataFrame, reference: str | None, threshold: float) -> pd.DataFrame:
    """The summary with formatted cells, the columns shown in summary.md and summary.tex."""
    if summary.empty:
        return pd.DataFrame(columns=["task", "variant", "seeds", "final score (mean ± std)", "IQM [95% CI]"])
    task = summary["task"].where(summary["score_kind"] != "return", summary["task"] + " (return)")
    out = pd.DataFrame({
        "task": task, "variant": summary["variant"], "seeds": summary.apply(_seeds, axis=1),
        "final score (mean ± std)": summary.apply(_mean_std, axis=1),
        "IQM [95% CI]": summary.apply(_iqm, axis=1),
        LAST3: summary.apply(_last3, axis=1),
        FELL_BACK: summary.apply(_fell_back, axis=1),
        GAP: summary.apply(_gap, axis=1),
        f"solved (≥ {SOLVED:g})": summary.apply(_solved, axis=1),
        "budget (steps)": summary["budget_step"].map(fmt_steps),
    })
    for b in BUDGETS:
        out[f"@{int(b * 100)}%"] = summary[f"score_at_{int(b * 100)}"].map(_num)
    out["IQM @50% [95% CI]"] = summary.apply(lambda row: _point_ci(row, "iqm_at_50"), axis=1)
    out[f"steps to {threshold:g}"] = summary[f"steps_to_{threshold:g}"].map(fmt_steps)
    if summary["success"].notna().any():
        out["success"] = summary["success"].map(lambda x: "–" if not math.isfinite(x) else f"{x:.2f}")
    if reference is not None:
        out[f"P(> {reference}) [95% CI]"] = summary.apply(_poi, axis=1)
    return out


def write_csv(summary: pd.DataFrame, path: Path) -> Path:
    summary.to_csv(path, index=False, float_format="%.6g")
    return path


def write_markdown(display: pd.DataFrame, notes: list[str], path: Path) -> Path:
    cols = list(display.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in display.iterrows():
        lines.append("| " + " | ".join(str(row[c]).replace("|", "\\|") for c in cols) + " |")
    body = "\n".join(lines)
    note_text = "\n".join(f"- {n}" for n in notes)
    path.write_text(f"# Summary\n\n{body}\n\n{note_text}\n")
    return path


_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
        "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}


def tex_escape(text: str) -> str:
    out = "".join(_TEX.get(ch, ch) for ch in str(text))
    return out.replace("±", r"$\pm$").replace("–", "--").replace(">", r"$>$").replace("≥", r"$\geq$") \
        .replace("−", r"$-$")


def write_latex(display: pd.DataFrame, scopes: pd.Series, caption: str, path: Path) -> Path:
    cols = list(display.columns)
    lines = [r"\begin{table}[t]", r"\centering", r"\small", f"\\caption{{{tex_escape(caption)}}}",
             r"\begin{tabular}{ll" + "r" * (len(cols) - 2) + "}", r"\toprule",
             " & ".join(tex_escape(c) for c in cols) + r" \\", r"\midrule"]
    prev_task, prev_scope = None, None
    for (_, row), scope in zip(display.iterrows(), scopes, strict=True):
        if prev_task is not None and (row["task"] != prev_task or scope != prev_scope):
            lines.append(r"\midrule")
        task = tex_escape(row["task"]) if row["task"] != prev_task else ""
        cells = [task] + [tex_escape(row[c]) for c in cols[1:]]
        lines.append(" & ".join(cells) + r" \\")
        prev_task, prev_scope = row["task"], scope
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    path.write_text("\n".join(lines) + "\n")
    return path


def print_report(console: Console, summary: pd.DataFrame, reference: str | None, files: list[Path],
                 warnings: list[str]) -> None:
    table = Table(title="RLPD report: final normalized score (%)", header_style="bold")
    for col, justify in (("task", "left"), ("variant", "left"), ("seeds", "right"),
                         ("final (mean ± std)", "right"), ("IQM [95% CI]", "right"), ("last-3 IQM", "right"),
                         ("fell back", "right"), ("final − best", "right")):
        table.add_column(col, justify=justify)
    if reference is not None:
        table.add_column(f"P(> {reference})", justify="right")
    prev = None
    for _, row in summary.iterrows():
        if prev is not None and row["task"] != prev:
            table.add_section()
        label = row["task"] + (" (return)" if row["score_kind"] == "return" else "")
        cells = [label if row["task"] != prev else "", row["variant"], _seeds(row), _mean_std(row), _iqm(row),
                 _last3(row), _fell_back(row), _gap(row)]
        if reference is not None:
            cells.append(_poi(row))
        table.add_row(*[Text(c) for c in cells], style="bold" if row["scope"] != "task" else None)
        prev = row["task"]
    show(console, table)
    for w in warnings:
        console.print(f"[yellow]warning:[/] {escape(w)}", highlight=False, soft_wrap=True)
    console.print(f"[bold]{len(files)} files written:[/]")
    for f in files:
        console.print(f"  {escape(str(f))}", highlight=False, soft_wrap=True)  # a path is never wrapped


def resources_frame(runs: pd.DataFrame) -> pd.DataFrame:
    """Per task x variant: wall time, env steps/s and peak memory of the runs (from status.json)."""
    frame = runs.assign(steps=pd.to_numeric(runs["status_step"], errors="coerce"))
    # Time spent rendering evaluation videos is not training: it stays out of env steps/s.
    video = frame["video_time_s"].fillna(0.0) if "video_time_s" in frame else 0.0
    frame["env_steps_per_s"] = frame["steps"] / (frame["wall_time_s"] - video)
    grouped = frame.groupby(["task", "variant"], sort=False)
    return pd.DataFrame({
        "runs": grouped.size(),
        "done": grouped["state"].apply(lambda s: int((s == "done").sum())),
        "steps": grouped["steps"].max(),
        "wall_time_s_mean": grouped["wall_time_s"].mean(),
        "wall_time_s_max": grouped["wall_time_s"].max(),
        "env_steps_per_s_mean": grouped["env_steps_per_s"].mean(),
        "peak_rss_mb_max": grouped["peak_rss_mb"].max(),
    }).reset_index()


def write_resources(frame: pd.DataFrame, out: Path) -> list[Path]:
    """resources.csv and resources.md: what each group of runs cost on the machine that ran it."""
    csv_path, md_path = out / "resources.csv", out / "resources.md"
    frame.to_csv(csv_path, index=False, float_format="%.6g")
    lines = ["# Resources", "",
             "| task | variant | runs | steps | wall time per run (mean / max) | env steps/s (mean) | peak RSS (MB) |",
             "|---|---|---|---|---|---|---|"]
    for row in frame.itertuples(index=False):
        lines.append(f"| {row.task} | {row.variant} | {row.runs} | {_fmt_int(row.steps)} | "
                     f"{_fmt_s(row.wall_time_s_mean)} / {_fmt_s(row.wall_time_s_max)} | "
                     f"{_fmt_num(row.env_steps_per_s_mean, 1)} | {_fmt_num(row.peak_rss_mb_max, 0)} |")
    lines += ["", "Wall time includes evaluation; env steps/s = steps / (wall time - video rendering time); "
              "peak RSS of the worker process."]
    md_path.write_text("\n".join(lines) + "\n")
    return [csv_path, md_path]


def _fmt_int(v: float) -> str:
    return "–" if v != v else f"{int(v):,}"


def _fmt_s(v: float) -> str:
    return "–" if v != v else f"{v:.0f} s"


def _fmt_num(v: float, digits: int) -> str:
    return "–" if v != v else f"{v:,.{digits}f}"
