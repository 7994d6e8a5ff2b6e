"""The Python API (rlpd_cli.api) runs a tiny suite and loads its results; the CLI rows match it.

The run asks for W&B while `import wandb` fails in its worker (a package on PYTHONPATH that raises
ImportError, which is what an uninstalled tracker looks like): one warning, and the run still finishes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pandas as pd

from rlpd_cli import api
from rlpd_cli.agents.config import AgentConfig
from rlpd_cli.results import EVAL_COLUMNS
from rlpd_cli.specs import Budget, LoggingConfig, RunSpec, TaskEntry
from tests.test_runner import rlpd, tiny_suite


def test_api_runs_a_suite_loads_results_and_survives_a_tracker_that_cannot_import(tmp_path, minari_store,
                                                                                    monkeypatch):
    broken = tmp_path / "site"
    (broken / "wandb").mkdir(parents=True)
    (broken / "wandb" / "__init__.py").write_text("raise ImportError('wandb is broken in this test')\n")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(broken), *(p for p in sys.path if p)]))
    out = tmp_path / "out"
    suite = api.load_suite(tiny_suite(tmp_path, steps=120), log="wandb")  # evaluations at 0 and 120
    assert suite.logging.trackers == ["wandb"]
    planned = api.plan(suite, out)
    assert [r.state for r in planned] == ["new"]

    result = api.run(suite, out, quiet=True)
    assert result.ok and result.count("done") == 1
    (run,) = api.plan(suite, out)
    assert run.state == "done"
    status = run.run_dir.read_status()
    assert "wandb is not installed" in status["warning"] and "pip install -e '.[wandb]'" in status["warning"]
    assert run.run_dir.worker_log.read_text().count("warning: wandb is not installed") == 1

    frame = api.load_results(out)
    assert isinstance(frame, pd.DataFrame)
    assert list(frame["step"]) == [0, 120] and set(frame["task"]) == {"pointmaze-umaze"}
    evals = pd.read_csv(run.run_dir.path / "eval.csv")
    assert list(evals.columns) == EVAL_COLUMNS
    assert list(frame["normalized_score"]) == list(evals["normalized_score"])

    rows = api.status(out)
    assert rows[0]["state"] == "done" and rows[0]["run_id"] == run.spec.run_id
    cli_rows = json.loads(rlpd("status", str(out), "--format", "json").stdout)
    assert cli_rows == rows  # the CLI is a layer over the same call

    report = api.report(out)
    assert (report.out / "index.html").exists() and report.summary["n"].tolist() == [1]


def test_trackers_and_video_settings_keep_existing_run_ids():
    # Computed with the code before trackers and videos existed (commit eeb221f), with the init of then.
    base = RunSpec(suite="s", task=TaskEntry(name="pointmaze-umaze"), variant="rlpd", seed=0, agent=AgentConfig(kernel_init="he_normal"),
                   budget=Budget())
    assert base.run_id == "20706bd4569f"
    other = RunSpec(suite="s", task=TaskEntry(name="hopper-medium", reward_scale=2.0), variant="v", seed=3,
                    agent=AgentConfig(utd=5, hidden_dim=64, kernel_init="he_normal"), budget=Budget(steps=1000, eval_every=100))
    assert other.run_id == "f67230f50dbd"
    extras = other.model_copy(update={"budget": Budget(steps=1000, eval_every=100, video_every=100),
                                      "logging": LoggingConfig(trackers=["wandb", "tensorboard"])})
    assert extras.run_id == "f67230f50dbd"


def test_cli_flags_set_trackers_and_videos_and_reject_unknown_trackers(tmp_path):
    suite = tiny_suite(tmp_path)
    loaded = api.load_suite(suite, log=["tensorboard", "wandb"], video=True)
    assert loaded.logging.trackers == ["tensorboard", "wandb"] and loaded.overrides.budget["video_every"] == 1
    (run,) = api.plan(loaded, tmp_path / "out")
    assert run.spec.budget.video_every == 1 and run.spec.logging.trackers == ["tensorboard", "wandb"]
    bad = rlpd("run", str(suite), "--log", "mlflow", "--dry-run")
    assert bad.returncode == 2 and "unknown tracker" in bad.stderr and "Traceback" not in bad.stderr


def test_every_api_function_is_documented_and_listed():
    """Every public function of the API (what the CLI's commands call: tests/test_architecture.py checks that
    cli.py imports nothing else of ours) has a docstring and is listed in the API's module docstring and in
    the README's Python API section."""
    import inspect
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    public = [name for name, f in vars(api).items()
              if inspect.isfunction(f) and f.__module__ == api.__name__ and not name.startswith("_")]
    assert len(public) > 30
    for name in public:
        assert inspect.getdoc(getattr(api, name)), name
        assert re.search(rf"\b{name}\b", api.__doc__), f"{name} is not in api.py's docstring"
        assert f"`{name}`" in readme, f"{name} is not in the README's Python API section"


def test_rlpd_help_loads_no_heavy_module():
    """`rlpd --help` imports the API, not what its functions use (numpy, pydantic, pandas, JAX, ...)."""
    heavy = ("numpy", "pydantic", "pandas", "matplotlib", "jax", "gymnasium", "minari", "ray", "yaml")
    code = f"import sys, rlpd_cli.cli; print([m for m in {heavy!r} if m in sys.modules])"
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert loaded.strip() == "[]", loaded
