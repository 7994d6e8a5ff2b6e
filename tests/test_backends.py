"""The cluster backends with real engines: a local Ray cluster, and submitit's local (scheduler-less) cluster."""

from __future__ import annotations

import pandas as pd
from typer.testing import CliRunner

from rlpd_cli.cli import app
from rlpd_cli.launch import launch, slurm_backend
from rlpd_cli.plan import plan_suite
from rlpd_cli.results import find_run_dirs
from rlpd_cli.specs import load_suite
from tests.test_runner import tiny_suite


def test_ray_backend_runs_a_suite_on_a_local_ray_cluster(tmp_path, minari_store):
    out = tmp_path / "out"
    suite = tiny_suite(tmp_path, steps=200, seeds=2)
    result = CliRunner().invoke(app, ["run", str(suite), "--out", str(out), "--backend", "ray", "--workers", "2"])
    assert result.exit_code == 0, result.output
    runs = list(find_run_dirs(out))
    assert len(runs) == 2 and all(rd.read_status()["state"] == "done" for rd in runs)
    assert all(list(pd.read_csv(rd.path / "eval.csv")["step"]) == [0, 150, 200] for rd in runs)


def test_slurm_backend_through_submitit(tmp_path, minari_store):
    out = tmp_path / "out"
    suite = load_suite(tiny_suite(tmp_path, steps=200))
    runs = plan_suite(suite, out)
    result = launch(runs, slurm_backend(1, tmp_path / "submitit", {"timeout_min": 10}, cluster="local"))
    assert result.ok, [rd.read_status() for rd in find_run_dirs(out)]
    (rd,) = find_run_dirs(out)
    assert rd.read_status()["state"] == "done"
    assert list(pd.read_csv(rd.path / "eval.csv")["step"]) == [0, 150, 200]
