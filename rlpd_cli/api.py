"""The Python API: what the `rlpd` commands do, as calls (notebooks, scripts). The CLI is a thin layer over it.

    from rlpd_cli import api as rlpd

    suite = rlpd.load_suite("suites/quickstart.yaml", overrides=["budget.steps=20000"], log=["tensorboard"])
    runs = rlpd.plan(suite, out="results")            # [PlannedRun]: spec (RunSpec), run_dir, state
    result = rlpd.run(suite, out="results", workers=2)  # LaunchResult: by_state, ok, interrupted
    df = rlpd.load_results("results/quickstart")      # tidy DataFrame: one row per evaluation of a run
    rep = rlpd.report("results/quickstart")           # writes results/quickstart/report/, returns ReportResult
    rlpd.status("results")                            # one dict per run directory
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich.console import Console

if TYPE_CHECKING:
    import pandas as pd

    from rlpd_cli.launch import LaunchResult
    from rlpd_cli.plan import PlannedRun, Variant
    from rlpd_cli.report import ReportResult
    from rlpd_cli.specs import Suite

TRACKERS = ("wandb", "tensorboard")


def load_suite(path: str | Path, overrides: Sequence[str] | None = None, *,
               log: Sequence[str] | str | None = None, video: bool = False) -> Suite:
    """Read and validate a suite YAML. `overrides`: what `--set` takes ("agent.utd=5"); `log`: trackers
    (["wandb", "tensorboard"]) replacing the suite's `logging.trackers`; `video`: a video at every evaluation
    (`budget.video_every=1`). Raises SuiteError (file:line) on bad input."""
    from rlpd_cli import runner

    overrides = list(overrides or [])
    trackers = tracker_list(log)
    if trackers is not None:
        overrides.append(f"logging.trackers=[{', '.join(trackers)}]")
    if video:
        overrides.append("budget.video_every=1")
    return runner.load(Path(path), overrides)


def tracker_list(log: Sequence[str] | str | None) -> list[str] | None:
    """'wandb,tensorboard' or ['wandb'] -> checked tracker names; None when not given."""
    from rlpd_cli.errors import SuiteError

    if log is None:
        return None
    names = [n.strip().lower() for n in (log.split(",") if isinstance(log, str) else log) if n.strip()]
    bad = [n for n in names if n not in TRACKERS and n != "none"]
    if bad:
        raise SuiteError(f"--log {bad[0]!r}: unknown tracker", hint=f"use a comma-separated subset of "
                         f"{','.join(TRACKERS)} (or none)")
    return [n for n in names if n != "none"]


def _suite(suite: Suite | str | Path) -> Suite:
    from rlpd_cli.specs import Suite

    return suite if isinstance(suite, Suite) else load_suite(suite)


def plan(suite: Suite | str | Path, out: str | Path = "results", *, seeds: int | Sequence[int] | None = None,
         tasks: Sequence[str] | None = None, variants: Sequence[str] | None = None,
         variant_table: dict[str, Variant] | None = None) -> list[PlannedRun]:
    """Every run of a suite (tasks x variants x seeds), each with its run directory and state; writes nothing.

    `seeds`: a count N (seeds 0..N-1) or a list of seeds; either way a seed's run id is the one the full count
    gives it. Default: the suite's.
    """
    from rlpd_cli import runner

    seeds = seeds if seeds is None or isinstance(seeds, int) else list(seeds)
    return runner.plan(_suite(suite), Path(out), seeds=seeds, tasks=list(tasks) if tasks else None,
                       variants=list(variants) if variants else None, variant_table=variant_table)


def ablation_variants(factors: Sequence[str], levels: Sequence[str] = ()) -> dict[str, Variant]:
    """The variants of `rlpd ablate --factor F --levels ...` (pass to plan/run as variant_table)."""
    from rlpd_cli import runner

    return runner.ablation_variants(list(factors), list(levels))


def run(suite: Suite | str | Path, out: str | Path = "results", *, seeds: int | Sequence[int] | None = None,
        tasks: Sequence[str] | None = None, variants: Sequence[str] | None = None,
        variant_table: dict[str, Variant] | None = None, workers: int | None = None, force: bool = False,
        backend: str | None = None, ray_address: str | None = None, download: bool = False,
        console: Console | None = None, quiet: bool = False, wait: bool = False) -> LaunchResult:
    """Run a suite like `rlpd run`: finished runs are skipped (a run id done in another folder under `out`
    is reused), each run in its own worker process.

    Returns the LaunchResult (`.ok`, `.complete`, `.by_state`, `.interrupted`, `.reused`); failed runs do not
    raise, their status.json says why. A run another process is running is left to it (`by_state["running
    elsewhere"]`, so `.complete` is False); `wait` follows it to its end. `quiet` hides the progress display.
    """
    from rlpd_cli import runner

    suite = _suite(suite)
    runs = plan(suite, out, seeds=seeds, tasks=tasks, variants=variants, variant_table=variant_table)
    console = console or Console(quiet=quiet)
    return runner.execute(suite, runs, Path(out), console=console, force=force, workers=workers, backend=backend,
                          ray_address=ray_address, download=download, wait=wait)


def load_results(path: str | Path, include_diverged: bool = False) -> pd.DataFrame:
    """The tidy frame the report uses: one row per evaluation of every usable run below `path`.

    Columns: suite, task, domain, variant, seed, run_id, config_id, state, in_progress, step, score,
    normalized_score, episode_return, success_rate, episode_length, q_max, q_mean, critic_loss, and one
    column per ablation factor. Which runs count (and why) is documented in rlpd_cli/report/collect.py.
    """
    from rlpd_cli.report.collect import collect

    return collect(Path(path), include_diverged=include_diverged).evals.drop(columns=["run_id_key"],
                                                                            errors="ignore")


def report(path: str | Path, out: str | Path | None = None, *, formats: Sequence[str] = ("png",),
           reference: str = "rlpd", console: Console | None = None) -> ReportResult:
    """Write the report of `path` (default into PATH/report/): summary tables, figures, index.html."""
    from rlpd_cli.report import build_report

    return build_report(Path(path), out=Path(out) if out is not None else None, formats=tuple(formats),
                        reference=reference, console=console)


def require_run_dirs(path: str | Path) -> list:
    """The run directories below `path` (RunDir); UsageError (exit 2) when it is missing or holds none."""
    from rlpd_cli.errors import UsageError
    from rlpd_cli.results import find_run_dirs

    root = Path(path)
    hint = "run a suite first, e.g. `rlpd run suites/quickstart.yaml`, or point at the folder it wrote (results/)"
    if not root.exists():
        raise UsageError(f"{root}: no such directory", hint=hint)
    if not root.is_dir():
        raise UsageError(f"{root}: not a directory", hint=hint)
    runs = list(find_run_dirs(root))
    if not runs:
        raise UsageError(f"{root}: no run directories found (folders with a run.json) below it", hint=hint)
    return runs


def status(path: str | Path = "results") -> list[dict[str, Any]]:
    """One row per run directory below `path`: run, task, variant, seed, state, step, total_steps, score,
    wall_time_s, note. Raises UsageError (an RlpdError) when there is none."""
    root = Path(path)
    runs = require_run_dirs(root)
    rows = []
    for rd in runs:
        st = rd.read_status()
        try:
            spec = rd.read_spec_dict()
        except (OSError, ValueError):
            spec = {}
        state = st.get("state", "queued")
        error = str(st.get("error") or "").strip().splitlines()
        note = error[-1] if error and state != "done" else str(st.get("warning") or "")
        if st.get("reused_from") and not note:
            note = f"reused from {st['reused_from']} (same run id)"
        score = st.get("latest_score")
        rows.append({
            "run": str(rd.path.relative_to(root)), "task": (spec.get("task") or {}).get("name"),
            "variant": spec.get("variant"), "seed": spec.get("seed"), "run_id": spec.get("run_id"), "state": state,
            "step": int(st.get("step") or 0), "total_steps": int(st.get("total_steps") or 0),
            "score": float(score) if isinstance(score, int | float) else None,
            "wall_time_s": st.get("wall_time_s"), "note": note,
        })
    return rows
