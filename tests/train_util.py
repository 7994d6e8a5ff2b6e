"""Running train.run in the test process, optionally stopped (as Ctrl-C does) at one logged step."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from rlpd_cli import train
from rlpd_cli.cli import app
from rlpd_cli.results import RunDir, find_run_dirs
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


def run_one_run_suite(tmp_path: Path, name: str, text: str) -> tuple[RunDir, Path]:
    """Write the suite YAML `text` to tmp_path/<name>.yaml, `rlpd run` it into tmp_path/out, and return its one
    run dir (finished: state done) and the results root."""
    suite = tmp_path / f"{name}.yaml"
    suite.write_text(text)
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(suite), "--out", str(out)])
    assert result.exit_code == 0, result.output
    (rd,) = find_run_dirs(out)
    assert rd.read_status()["state"] == "done"
    return rd, out

