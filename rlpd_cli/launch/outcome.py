"""What a worker's exit means for its run: the states a worker could not record itself."""

from __future__ import annotations

import signal
import time
from pathlib import Path

from rlpd_cli.results import RunDir
from rlpd_cli.worker import EXIT_BUSY

LOG_TAIL_LINES = 20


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
