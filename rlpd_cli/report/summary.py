"""The summary table: per task x variant, per domain x variant, and over all tasks.

Definitions (also in docs/report.md, which explains every column, and in the docstrings below):

* final score: a run's last evaluation; a run in progress counts with its latest one (and is counted in
  `running`, so the table can mark it);
* mean +- std over seeds (sample std, ddof=1; NaN for one seed);
* IQM with a 95 % stratified-bootstrap percentile CI (stats.py); no CI for one seed;
* score at a budget: each seed interpolated at 25/50/100 % of the task's *common* step (the last step every
  included run of that task reached, over all variants, so variants are compared at equal steps), then
  averaged over seeds;
* steps to threshold: first evaluation step at which the seed-mean curve reaches the threshold (50 by
  default), NaN if never; 0 if it does during offline pre-training (negative steps, IQL + fine-tuning);
* steps count from 0 = the first online step: budget fractions are of the online budget, so pre-training
  (steps -pretrain_steps..0) never shifts them;
* probability of improvement over the reference variant on final scores (ties 1/2), with a CI;
* stability (stability.py, on the online phase, steps >= 0): last-3 IQM (IQM over seeds of each seed's mean
  over its last 3 evaluations, CI as IQM's); fell back (share of seeds that fell >= 50 points below their
  best so far; a stratified-bootstrap CI over seeds, one resample shared with final - best and last-3);
  final - best (mean over seeds); solved (seeds that reached 90) and how many of them fell back after. A run
  in progress counts with the evaluations it has: a fall already seen stays, final - best can still change.
  Tasks scored by raw return get last-3 and final - best in return units and no fell-back share;
* domain and "all" rows pool the tasks' runs (IQM stratified over tasks, PoI averaged over tasks, budgets
  averaged over tasks, mean +- std over seed numbers of the per-seed task average); tasks without a
  normalized score are left out of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from rlpd_cli.report import curves, stability, stats
from rlpd_cli.report.collect import EXCLUDED, Collected

BUDGETS = (0.25, 0.5, 1.0)


@dataclass
class Scores:
    """Per-run arrays indexed once, shared by the summary and the plots."""

    collected: Collected
    runs: dict[tuple[str, str], dict[str, curves.Run]] = field(default_factory=dict)
    seed: dict[str, int] = field(default_factory=dict)
    in_progress: dict[str, bool] = field(default_factory=dict)
    domain: dict[str, str] = field(default_factory=dict)
    kind: dict[str, str] = field(default_factory=dict)
    success: dict[tuple[str, str], float] = field(default_factory=dict)
    tasks: list[str] = field(default_factory=list)
    variants: list[str] = field(default_factory=list)
    _common: dict[str, float] = field(default_factory=dict)
    _stability: dict[tuple[str, str], list[stability.SeedStability]] = field(default_factory=dict)

    @classmethod
    def build(cls, collected: Collected) -> Scores:
        ev = collected.evals
        out = cls(collected)
        if ev.empty:
            return out
        per_run = ev.drop_duplicates("run_id_key")
        out.seed = dict(zip(per_run["run_id_key"], per_run["seed"].astype(int), strict=True))
        out.in_progress = dict(zip(per_run["run_id_key"], per_run["in_progress"].astype(bool), strict=True))
        out.domain = dict(zip(per_run["task"], per_run["domain"], strict=True))
        out.kind = dict(zip(ev["task"], ev["score_kind"], strict=False))
        for (task, variant), g in ev.groupby(["task", "variant"], sort=True):
            runs = curves.runs_of(g)
            if runs:
                out.runs[(task, variant)] = runs
                ok = curves.runs_of(g, "success_rate")
                out.success[(task, variant)] = float(np.mean([curves.final(r) for r in ok.values()])) \
                    if ok else float("nan")
        out.tasks = sorted({t for t, _ in out.runs}, key=lambda t: (out.domain[t], t))  # panels grouped by domain
        out.variants = sorted({v for _, v in out.runs})
        return out

    def finals(self, task: str, variant: str) -> np.ndarray:
        return np.array([curves.final(r) for r in self.runs.get((task, variant), {}).values()])

    def by_seed(self, task: str, variant: str) -> dict[int, curves.Run]:
        return {self.seed[k]: r for k, r in self.runs.get((task, variant), {}).items()}

    def common_step(self, task: str) -> float:
        """The last step every finished run of the task reached (all runs if none has finished)."""
        if task not in self._common:
            runs = [(k, r) for (t, _), rs in self.runs.items() if t == task for k, r in rs.items()]
            done = [r[0][-1] for k, r in runs if not self.in_progress[k]]
            ends = done or [r[0][-1] for _, r in runs]
            self._common[task] = float(min(ends)) if ends else float("nan")
        return self._common[task]

    def stability(self, task: str, variant: str) -> list[stability.SeedStability]:
        """Per seed with an online evaluation: best, final, last-3, how far it fell (stability.py)."""
        key = (task, variant)
        if key not in self._stability:
            per_seed = (stability.seed_stability(r) for r in self.runs.get(key, {}).values())
            self._stability[key] = [s for s in per_seed if s is not None]
        return self._stability[key]

    def normalized_tasks(self, tasks: list[str] | None = None) -> list[str]:
        return [t for t in (tasks or self.tasks) if self.kind.get(t) == "normalized"]

    def domains(self) -> dict[str, list[str]]:
        out: dict[str, list[str]] = {}
        for t in self.normalized_tasks():
            out.setdefault(self.domain[t], []).append(t)
        return dict(sorted(out.items()))


def summarize(scores: Scores, reference: str | None, threshold: float = 50.0, seed: int = 0) -> pd.DataFrame:
    rows = []
    ref = reference if reference in scores.variants else None
    excluded = _excluded_counts(scores.collected)
    variants = sorted(set(scores.variants) | {v for _, v in excluded})
    order = ([ref] if ref else []) + [v for v in variants if v != ref]
    tasks = scores.tasks + sorted({t for t, _ in excluded} - set(scores.tasks))
    for task in tasks:
        for variant in order:
            if (task, variant) in scores.runs:
                rows.append(_task_row(scores, task, variant, ref, threshold, excluded, seed))
            elif (task, variant) in excluded:
                # Every run failed or diverged: still a row, so the table says so.
                rows.append({"scope": "task", "domain": _domain(scores, task), "task": task, "variant": variant,
                             "n": 0, "n_tasks": 1, "running": 0, "excluded": excluded[(task, variant)],
                             "score_kind": scores.kind.get(task, "normalized")})
    domains = scores.domains()
    # A one-task domain row would repeat its task row; "all tasks" only adds something over several domains.
    groups = [("domain", d, ts) for d, ts in domains.items() if len(ts) > 1]
    if len(domains) > 1:
        groups.append(("all", "all", [t for ts in domains.values() for t in ts]))
    for scope, name, tasks in groups:
        for variant in order:
            present = [t for t in tasks if (t, variant) in scores.runs]
            if present:
                rows.append(_group_row(scores, scope, name, present, variant, ref, threshold, excluded, seed))
    return pd.DataFrame(rows, columns=_columns(threshold))


def _columns(threshold: float) -> list[str]:
    return ["scope", "domain", "task", "variant", "n", "n_tasks", "running", "excluded", "final_mean", "final_std",
            "iqm", "iqm_lo", "iqm_hi", "budget_step", *[f"score_at_{int(b * 100)}" for b in BUDGETS],
            "iqm_at_50", "iqm_at_50_lo", "iqm_at_50_hi",
            f"steps_to_{threshold:g}", "success", "poi", "poi_lo", "poi_hi", *STABILITY_COLUMNS, "score_kind"]


STABILITY_COLUMNS = ["n_online", "last3_iqm", "last3_iqm_lo", "last3_iqm_hi", "n_fell_back", "fell_back",
                     "fell_back_lo", "fell_back_hi", "final_minus_best", "final_minus_best_lo",
                     "final_minus_best_hi", "n_solved", "n_fell_back_after_solving"]


def _excluded_counts(collected: Collected) -> dict[tuple[str, str], int]:
    r = collected.runs
    bad = r[r["state"].isin(EXCLUDED) & ~r["used"]]
    return {k: len(g) for k, g in bad.groupby(["task", "variant"])}


def _task_row(scores: Scores, task: str, variant: str, ref: str | None, threshold: float,
              excluded: dict[tuple[str, str], int], seed: int) -> dict:
    runs = scores.runs[(task, variant)]
    finals = scores.finals(task, variant)
    ci = stats.bootstrap_ci([finals], "iqm", seed=seed)
    budget = scores.common_step(task)
    row = {
        "scope": "task", "domain": scores.domain[task], "task": task, "variant": variant, "n": len(finals),
        "n_tasks": 1, "running": sum(scores.in_progress[k] for k in runs),
        "excluded": excluded.get((task, variant), 0), "final_mean": float(np.mean(finals)),
        "final_std": float(np.std(finals, ddof=1)) if len(finals) > 1 else float("nan"),
        "iqm": ci.point, "iqm_lo": ci.lo, "iqm_hi": ci.hi, "budget_step": budget,
        f"steps_to_{threshold:g}": curves.first_step_reaching(curves.task_curve(list(runs.values())), threshold),
        "success": _final_success(scores, task, variant), "score_kind": scores.kind.get(task, "normalized"),
    }
    for b in BUDGETS:
        row[f"score_at_{int(b * 100)}"] = _mean_of_finite([curves.value_at(r, b * budget) for r in runs.values()])
    row.update(_iqm_at_half({task: list(runs.values())}, {task: budget}, seed))
    row.update(_poi(scores, [task], variant, ref, seed))
    row.update(_stability(scores, [task], variant, seed))
    return row


def _group_row(scores: Scores, scope: str, name: str, tasks: list[str], variant: str, ref: str | None,
               threshold: float, excluded: dict[tuple[str, str], int], seed: int) -> dict:
    per_task = [scores.finals(t, variant) for t in tasks]
    ci = stats.bootstrap_ci(per_task, "iqm", seed=seed)
    by_seed = {t: scores.by_seed(t, variant) for t in tasks}
    seed_means = _seed_means({t: {s: curves.final(r) for s, r in rs.items()} for t, rs in by_seed.items()})
    row = {
        "scope": scope, "domain": name if scope == "domain" else "all", "task": f"all {name}" if scope == "domain"
        else "all tasks", "variant": variant, "n": int(sum(len(x) for x in per_task)), "n_tasks": len(tasks),
        "running": sum(scores.in_progress[k] for t in tasks for k in scores.runs[(t, variant)]),
        "excluded": sum(excluded.get((t, variant), 0) for t in tasks),
        "final_mean": float(np.mean(seed_means)),
        "final_std": float(np.std(seed_means, ddof=1)) if len(seed_means) > 1 else float("nan"),
        "iqm": ci.point, "iqm_lo": ci.lo, "iqm_hi": ci.hi, "budget_step": float("nan"),
        f"steps_to_{threshold:g}": curves.first_step_reaching(curves.domain_curve(by_seed), threshold),
        "success": float(np.nanmean([_final_success(scores, t, variant) for t in tasks]))
        if any(np.isfinite(_final_success(scores, t, variant)) for t in tasks) else float("nan"),
        "score_kind": "normalized",
    }
    for b in BUDGETS:
        vals = []
        for t in tasks:
            step = b * scores.common_step(t)
            vals.append(_mean_of_finite([curves.value_at(r, step) for r in scores.runs[(t, variant)].values()]))
        row[f"score_at_{int(b * 100)}"] = _mean_of_finite(vals)
    row.update(_iqm_at_half({t: list(scores.runs[(t, variant)].values()) for t in tasks},
                            {t: scores.common_step(t) for t in tasks}, seed))
    row.update(_poi(scores, tasks, variant, ref, seed))
    row.update(_stability(scores, tasks, variant, seed))
    return row


def _mean_of_finite(values: list[float]) -> float:
    """The mean of the finite values; NaN (and no RuntimeWarning on the user's terminal) when there is none, as
    for seeds still pre-training, which have no score at an online step yet."""
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def _iqm_at_half(runs: dict[str, list], budgets: dict[str, float], seed: int) -> dict[str, float]:
    """IQM [95 % CI] of the seeds' scores at 50 % of each task's budget (stratified over the tasks), the
    mid-budget comparison beside the final one; a seed not yet there counts as missing, not as 0."""
    per_task = [np.array([curves.value_at(r, 0.5 * budgets[t]) for r in rs], float) for t, rs in runs.items()]
    ci = stats.bootstrap_ci(per_task, "iqm", seed=seed)
    return {"iqm_at_50": ci.point, "iqm_at_50_lo": ci.lo, "iqm_at_50_hi": ci.hi}


def _domain(scores: Scores, task: str) -> str:
    runs = scores.collected.runs
    return str(runs.loc[runs["task"] == task, "domain"].iloc[0])


def _seed_means(finals: dict[str, dict[int, float]]) -> np.ndarray:
    """Per seed number, the mean final score over the tasks that have that seed."""
    seeds = sorted({s for per in finals.values() for s in per})
    return np.array([np.mean([per[s] for per in finals.values() if s in per]) for s in seeds])


def _poi(scores: Scores, tasks: list[str], variant: str, ref: str | None, seed: int) -> dict:
    nan = {"poi": float("nan"), "poi_lo": float("nan"), "poi_hi": float("nan")}
    if ref is None or variant == ref:
        return nan
    both = [t for t in tasks if (t, ref) in scores.runs]
    if not both:
        return nan
    ci = stats.poi_ci([scores.finals(t, variant) for t in both], [scores.finals(t, ref) for t in both], seed=seed)
    return {"poi": ci.point, "poi_lo": ci.lo, "poi_hi": ci.hi}


def _stability(scores: Scores, tasks: list[str], variant: str, seed: int) -> dict:
    """The stability columns over the seeds of `tasks` (stratified by task, one shared bootstrap resample)."""
    per_seed = [seeds for t in tasks if (seeds := scores.stability(t, variant))]
    flat = [s for seeds in per_seed for s in seeds]
    # A 50-point fall means something on the normalized scale (%) only, not in raw return units.
    normalized = all(scores.kind.get(t) == "normalized" for t in tasks)
    names = ["fell_back"] * normalized + ["final_minus_best", "last3_iqm"]
    per_task = [np.array([[float(s.fell_back)] * normalized + [s.gap, s.last3] for s in seeds]) for seeds in per_seed]
    found = dict(zip(names, stats.column_intervals(per_task, ["mean"] * normalized + ["mean", "iqm"], seed=seed),
                     strict=True))
    nan = float("nan")
    row: dict = {"n_online": len(flat)}
    for name in ("last3_iqm", "fell_back", "final_minus_best"):
        ci = found.get(name, stats.Interval(nan, nan, nan, 0))
        row[name], row[f"{name}_lo"], row[f"{name}_hi"] = ci.point, ci.lo, ci.hi
    for name, counted in (("n_fell_back", lambda s: s.fell_back), ("n_solved", lambda s: s.solved),
                          ("n_fell_back_after_solving", lambda s: s.fell_back_after_solving)):
        row[name] = sum(counted(s) for s in flat) if normalized else nan
    return row


def _final_success(scores: Scores, task: str, variant: str) -> float:
    return scores.success.get((task, variant), float("nan"))
