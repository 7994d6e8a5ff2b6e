"""Running train.run in the test process, optionally stopped (as Ctrl-C does) at one logged step."""

from __future__ import annotations

from pathlib import Path

import pytest

from rlpd_cli import train
from rlpd_cli.results import RunDir
from rlpd_cli.specs import RunSpec


def run_to_end(spec: RunSpec, path: Path, stop_at: int | None = None, monkeypatch=None) -> RunDir:
    """train.run in this process; with stop_at, a stop request lands after the update at that logged step,
    the run must checkpoint and raise KeyboardInterrupt, and is then resumed to its end."""
    run_dir = RunDir(path)
    run_dir.write_spec(spec)
    if stop_at is not None:
        real = train.check_finite

        def stop_then_check(metrics, step):
            if step == stop_at:
                train.request_stop()
            real(metrics, step)

        monkeypatch.setattr(train, "check_finite", stop_then_check)
        with pytest.raises(KeyboardInterrupt):
            train.run(spec, run_dir)
        train._stop_requested.clear()
        monkeypatch.setattr(train, "check_finite", real)
        assert (run_dir.checkpoint_dir / "loop.json").exists()
    train.run(spec, run_dir)
    return run_dir
