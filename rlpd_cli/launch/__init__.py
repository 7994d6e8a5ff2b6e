"""Put planned runs on workers and watch them through their run directories.

Every backend (local subprocesses, Ray, Slurm via submitit) starts the same worker,
`python -m rlpd_cli.worker RUN_DIR`, and every backend is watched the same way: by reading each run's
status.json. So progress, failure isolation and the summary are written once, here.
"""

from __future__ import annotations

import shutil
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console

from rlpd_cli.launch.progress import ProgressView
from rlpd_cli.plan import PlannedRun
from rlpd_cli.results import RunDir
from rlpd_cli.worker import EXIT_BUSY

LOG_TAIL_LINES = 20


# A run this launcher planned but found being run by another launcher (two `rlpd run` on one results root).
ELSEWHERE = "running elsewhere"


@dataclass
class LaunchResult:
    skipped: list[PlannedRun] = field(default_factory=list)
    by_state: dict[str, list[PlannedRun]] = field(default_factory=dict)
    interrupted: bool = False

    def count(self, state: str) -> int:
        return len(self.by_state.get(state, []))

    @property
    def ok(self) -> bool:
        return not self.interrupted and all(s in ("done", ELSEWHERE) for s in self.by_state if self.by_state[s])


def prepare(runs: list[PlannedRun], force: bool) -> tuple[list[PlannedRun], list[PlannedRun]]:
    """Write run.json for every run to execute. Finished runs are skipped unless --force (which clears them)."""
    todo, skipped = [], []
    for run in runs:
        if (run.done and not force) or run.run_dir.is_locked():
            skipped.append(run)  # finished, or being run right now by another launcher
            continue
        if force and run.run_dir.path.exists():
            shutil.rmtree(run.run_dir.path)
        run.run_dir.write_spec(run.spec)
        # An interrupted or crashed run keeps its checkpoint and resumes from it.
        run.run_dir.update_status(state="queued", total_steps=run.spec.budget.steps)
        todo.append(run)
    return todo, skipped


def finalize(run_dir: RunDir, returncode: int | None, note: str = "") -> str:
    """Record what a worker could not: a kill by signal, or an exit without a final state."""
    state = run_dir.state
    if state in ("done", "failed", "diverged", "interrupted") or returncode == EXIT_BUSY:
        return state
    if returncode is not None and returncode < 0:
        sig = signal.Signals(-returncode).name
        why = f"worker killed by {sig}" + (" (out of memory? the kernel's OOM killer sends SIGKILL)"
                                           if sig == "SIGKILL" else "")
    else:
        why = f"worker exited with code {returncode} without recording a result"
    tail = log_tail(run_dir.worker_log)
    run_dir.update_status(state="failed", error=f"{why}{note}" + (f"\n{tail}" if tail else ""),
                          finished_at=time.time())
    return "failed"


def mark_interrupted(run_dir: RunDir) -> None:
    """After Ctrl-C: a run that did not end on its own resumes from its checkpoint next time."""
    if run_dir.state not in ("done", "failed", "diverged"):
        run_dir.update_status(state="interrupted", error="interrupted; rerun the same command to resume")


def log_tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except FileNotFoundError:
        return ""


Backend = Callable[[list[PlannedRun], ProgressView], bool]
"""Runs every planned run; returns False if interrupted (Ctrl-C). Calls view.refresh() while it waits."""


def launch(runs: list[PlannedRun], backend: Backend, *, force: bool = False,
           console: Console | None = None) -> LaunchResult:
    console = console or Console()
    todo, skipped = prepare(runs, force)
    result = LaunchResult(skipped=skipped)
    if todo:
        view = ProgressView(todo, console)
        with view:
            completed = backend(start_order(todo), view)
        result.interrupted = not completed
    for run in todo:
        state = run.run_dir.state
        if state in ("queued", "running") and run.run_dir.is_locked():
            state = ELSEWHERE  # another launcher on this results root took it over; it finishes it there
        result.by_state.setdefault(state, []).append(run)
    return result


def start_order(runs: list[PlannedRun]) -> list[PlannedRun]:
    """The order runs are handed to workers: seed-major (every task x variant of seed 0, then seed 1, ...).

    A comparison across variants is readable after the first round, and the first seed of each config
    compiles its programs while the others load them from the compile cache (agents/xla_flags.py): with
    plan order (variant-major), two workers would start two seeds of one variant and both compile it.
    """
    return sorted(runs, key=lambda run: run.spec.seed)  # stable: plan order within a seed


def local_backend(workers: int, cpus: list[int] | None = None) -> Backend:
    from rlpd_cli.launch.local import run_local

    return lambda runs, view: run_local(runs, view, workers=workers, cpus=cpus)


def ray_backend(workers: int, address: str | None, cpus_per_run: int = 1, gpus_per_run: float = 0) -> Backend:
    from rlpd_cli.launch.ray import run_ray

    return lambda runs, view: run_ray(runs, view, workers=workers, address=address,
                                      cpus_per_run=cpus_per_run, gpus_per_run=gpus_per_run)


def slurm_backend(workers: int, folder: Path, parameters: dict, cluster: str | None = None) -> Backend:
    from rlpd_cli.launch.slurm import run_slurm

    return lambda runs, view: run_slurm(runs, view, workers=workers, folder=folder, parameters=parameters,
                                        cluster=cluster)
