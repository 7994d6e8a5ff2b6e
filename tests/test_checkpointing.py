"""Checkpoint fallback through the real CLI: a truncated newest checkpoint resumes from the previous one."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd

from rlpd_cli.results import find_run_dirs
from tests.test_runner import ctrl_c_after_step, tiny_suite


def test_truncated_checkpoint_falls_back_to_the_previous_one_and_says_so(tmp_path, minari_store):
    out = tmp_path / "out"
    # the worker is frozen before the Ctrl-C (ctrl_c_after_step), so the run cannot finish first and keep no
    # checkpoint to truncate
    cmd, output = ctrl_c_after_step(tiny_suite(tmp_path, steps=1200), out)  # checkpoint_every 100
    (rd,) = find_run_dirs(out)
    newest, previous = rd.path / "checkpoint", rd.path / "checkpoint.prev"
    newest_step = json.loads((newest / "loop.json").read_text())["step"]
    previous_step = json.loads((previous / "loop.json").read_text())["step"]
    assert previous_step % 100 == 0 and 200 <= previous_step <= newest_step

    # Nothing loadable: the run fails and the message names the remedy.
    saved = tmp_path / "saved-prev"
    shutil.copytree(previous, saved)
    for where in (newest, previous):
        (where / "buffer.npz").write_bytes((where / "buffer.npz").read_bytes()[:100])
    failed = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert failed.returncode != 0
    assert rd.read_status()["state"] == "failed"
    text = failed.stdout + failed.stderr
    assert "--force" in text and "no loadable checkpoint" in rd.read_status()["error"]
    assert "Traceback" not in text

    # Only the newest is truncated: the run resumes from the previous one, says so, and finishes.
    shutil.rmtree(previous)
    shutil.copytree(saved, previous)
    resumed = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    status = rd.read_status()
    assert status["state"] == "done"
    assert f"resumed from the previous checkpoint checkpoint.prev/ (step {previous_step})" in status["warning"]
    assert "resumed from the previous checkpoint" in rd.worker_log.read_text()
    evals = pd.read_csv(rd.path / "eval.csv")
    assert list(evals["step"]) == list(range(0, 1201, 150))  # rows after the restored step were redone once
    train = pd.read_csv(rd.path / "train.csv")
    assert train["step"].is_unique and train["step"].is_monotonic_increasing
    assert not newest.exists() and not previous.exists()  # a finished run keeps no checkpoint

    shown = subprocess.run([sys.executable, "-m", "rlpd_cli", "status", str(out)], capture_output=True, text=True)
    assert "resumed from the previous checkpoint" in shown.stdout


def test_save_keeps_the_newest_and_the_previous_checkpoint_only(tmp_path):
    from rlpd_cli import agents
    from rlpd_cli.agents.config import AgentConfig
    from rlpd_cli.checkpointing import Checkpoint, LoopState
    from rlpd_cli.data import ReplayBuffer

    agent = agents.create_agent(AgentConfig(hidden_dim=8, ensemble_size=2), 3, 2, seed=0)
    buffer = ReplayBuffer(3, 2, 10)
    ckpt = Checkpoint(tmp_path / "checkpoint")
    assert ckpt.load_latest(agent, buffer) is None
    rng = np.random.default_rng(0)
    for step in (100, 200, 300):
        ckpt.save(agent, buffer, rng, LoopState(step=step))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint", "checkpoint.prev"]
    assert json.loads((tmp_path / "checkpoint.prev" / "loop.json").read_text())["step"] == 200
    notes: list[str] = []
    (tmp_path / "checkpoint" / "loop.json").write_text("{")
    _, _, _, state = ckpt.load_latest(agent, buffer, warn=notes.append)
    assert state.step == 200
    assert len(notes) == 1 and notes[0].startswith("checkpoint checkpoint/:") and "checkpoint.prev/ (step 200)" in notes[0]
