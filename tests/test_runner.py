"""The runner end to end, with the real worker subprocesses and a tiny real training config."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rich.console import Console
from typer.testing import CliRunner

from rlpd_cli import api
from rlpd_cli.cli import app
from rlpd_cli.results import EVAL_COLUMNS, TRAIN_COLUMNS, find_run_dirs

TINY_AGENT = "{hidden_dim: 16, ensemble_size: 2, num_min_qs: 2, utd: 2, batch_size: 32, init_temperature: 0.1}"


def tiny_suite(tmp_path: Path, name: str = "tiny", steps: int = 300, variants: str = "rlpd: {}",
               seeds: int = 1, task: str = "pointmaze-umaze") -> Path:
    """A real suite, sized for seconds: 2 tiny critics, UTD 2, evaluation every 150 steps."""
    path = tmp_path / f"{name}.yaml"
    lines = [
        f"name: {name}",
        f"seeds: {seeds}",
        f"budget: {{steps: {steps}, start_training: 100, eval_every: 150, eval_episodes: 2, log_every: 50, "
        "checkpoint_every: 100}",
        f"agent: {TINY_AGENT}",
        f"tasks: [{task}]",
        "variants:",
        *[f"  {v.strip()}" for v in variants.split("\n")],
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def rlpd(*args: str, env: dict | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rlpd_cli", *args], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, **(env or {})})


def statuses(out: Path) -> dict[str, dict]:
    return {str(rd.path.relative_to(out)): rd.read_status() for rd in find_run_dirs(out)}


def test_dry_run_writes_nothing(tmp_path, minari_store):
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(tiny_suite(tmp_path)), "--out", str(out), "--dry-run",
                                      "--seeds", "3"])
    assert result.exit_code == 0, result.output
    assert "3 planned run(s)" in result.output and "pointmaze-umaze" in result.output
    assert not out.exists()


def test_two_runs_through_real_workers_then_rerun_skips(tmp_path, minari_store):
    out = tmp_path / "out"
    suite = tiny_suite(tmp_path, variants="rlpd: {}\n  online: {algo: online}")
    result = CliRunner().invoke(app, ["run", str(suite), "--out", str(out), "--workers", "2"])
    assert result.exit_code == 0, result.output
    assert "final score, IQM [95% CI] over 1 seed(s)" in result.output and "Verdict: pointmaze-umaze" in result.output
    runs = list(find_run_dirs(out))
    assert len(runs) == 2
    for rd in runs:
        status = rd.read_status()
        assert status["state"] == "done" and status["step"] == 300
        assert rd.read_spec().run_id == rd.path.name.split("-")[-1]
        evals = pd.read_csv(rd.path / "eval.csv")
        assert list(evals.columns) == EVAL_COLUMNS
        assert list(evals["step"]) == [0, 150, 300]
        assert evals["normalized_score"].between(0, 100).all()
        train = pd.read_csv(rd.path / "train.csv")
        assert list(train.columns) == TRAIN_COLUMNS
        assert list(train["step"]) == [150, 200, 250, 300]  # updates start after 100 random steps
        assert train["critic_loss"].notna().all() and train["q_max"].notna().all()
        # issue 10's instrumentation: online episodes (umaze's horizon is 300: at least the time-out ends one)
        assert train["online_episodes"].sum() >= 1 and train["online_success"].notna().any()
        assert train["action_saturation"].between(0, 1).all()
        if rd.read_spec().variant == "rlpd":  # both halves in every batch: Q per half
            assert train[["q_mean_online", "q_mean_offline", "q_max_online", "q_max_offline"]].notna().all().all()
        assert not (rd.path / "checkpoint").exists()
    mtimes = {rd.path: (rd.path / "eval.csv").stat().st_mtime for rd in runs}

    again = CliRunner().invoke(app, ["run", str(suite), "--out", str(out)])
    assert again.exit_code == 0, again.output
    assert "2 finished run(s) skipped" in again.output
    assert {rd.path: (rd.path / "eval.csv").stat().st_mtime for rd in find_run_dirs(out)} == mtimes
    plan = CliRunner().invoke(app, ["run", str(suite), "--out", str(out), "--dry-run", "--force"],
                              env={"COLUMNS": "250"})
    assert plan.exit_code == 0 and plan.output.count("done (rerun: --force)") == 2, plan.output
    assert "done (skip)" not in plan.output

    # A second launcher that planned these runs before the first finished them starts their workers late:
    # a worker must leave a finished run alone (it once reran and overwrote it).
    stale = subprocess.run([sys.executable, "-m", "rlpd_cli.worker", str(runs[0].path)], capture_output=True,
                           text=True, timeout=120)
    assert stale.returncode == 0 and "finished by another process" in stale.stderr, stale.stderr
    assert (runs[0].path / "eval.csv").stat().st_mtime == mtimes[runs[0].path]
    assert runs[0].read_status()["state"] == "done"

    changed = CliRunner().invoke(app, ["run", str(suite), "--out", str(out), "--variants", "rlpd",
                                       "--set", "agent.utd=1"])
    assert changed.exit_code == 0, changed.output
    assert len(list(find_run_dirs(out))) == 3  # a changed config is a new run dir, the old one is kept


def test_workers_get_runs_seed_major(tmp_path, minari_store):
    from rlpd_cli.launch import launch

    suite = api.load_suite(tiny_suite(tmp_path, variants="rlpd: {}\n  online: {algo: online}", seeds=2))
    runs = api.plan(suite, tmp_path / "out")
    assert [(r.spec.variant, r.spec.seed) for r in runs] == [("rlpd", 0), ("rlpd", 1), ("online", 0), ("online", 1)]
    handed: list[tuple[str, int]] = []

    def backend(todo, view):
        handed.extend((r.spec.variant, r.spec.seed) for r in todo)
        return True

    launch(runs, backend, console=Console(file=io.StringIO()))
    assert handed == [("rlpd", 0), ("online", 0), ("rlpd", 1), ("online", 1)]


def test_a_run_another_launcher_takes_over_is_left_to_it_without_an_error(tmp_path, minari_store):
    """Two `rlpd run` on one results root: a run this launcher planned, then found locked by the other's
    worker, is reported as running elsewhere; the launch is still ok (it used to exit 1, "0 runs failed")."""
    from rlpd_cli.launch import ELSEWHERE, launch, local_backend

    suite = api.load_suite(tiny_suite(tmp_path, steps=200, seeds=2))
    runs = api.plan(suite, tmp_path / "out")
    held = []

    def backend(todo, view):  # the other launcher's worker takes seed 0 between planning and starting
        held.append(todo[0].run_dir.acquire())
        return local_backend(1)(todo, view)

    result = launch(runs, backend, console=Console(file=io.StringIO()))
    assert result.ok and [r.spec.seed for r in result.by_state[ELSEWHERE]] == [0]
    assert [r.spec.seed for r in result.by_state["done"]] == [1]
    assert runs[0].run_dir.state == "queued" and not (runs[0].run_dir.path / "eval.csv").exists()
    held[0].close()


def test_later_runs_of_a_config_load_its_programs_from_the_compile_cache(tmp_path, minari_store, monkeypatch):
    cache = tmp_path / "xla"
    monkeypatch.setenv("RLPD_COMPILE_CACHE", str(cache))
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    out = tmp_path / "out"
    suite = tiny_suite(tmp_path, steps=200)
    first = CliRunner().invoke(app, ["run", str(suite), "--out", str(out), "--workers", "1"])
    assert first.exit_code == 0, first.output
    (host_dir,) = cache.iterdir()  # one directory per host CPU type
    entries = {p.name for p in host_dir.iterdir() if p.name.endswith("-cache")}
    assert len(entries) >= 3  # update, acting, evaluation at least
    second = CliRunner().invoke(app, ["run", str(suite), "--out", str(out), "--workers", "1", "--seeds", "2"])
    assert second.exit_code == 0, second.output
    assert "1 finished run(s) skipped" in second.output
    # seed 1 is the same programs with other data: every one of them came from the cache, none was added
    assert {p.name for p in host_dir.iterdir() if p.name.endswith("-cache")} == entries

    monkeypatch.setenv("RLPD_COMPILE_CACHE", "off")
    from rlpd_cli.agents.xla_flags import compile_cache_dir

    assert compile_cache_dir() is None


def test_sigkilled_worker_is_failed_and_the_other_run_finishes(tmp_path, minari_store):
    out = tmp_path / "out"
    suite = tiny_suite(tmp_path, steps=1500, seeds=2)
    launcher = subprocess.Popen([sys.executable, "-m", "rlpd_cli", "run", str(suite), "--out", str(out),
                                 "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    victim = _wait_for(lambda: next((s for s in statuses(out).values()
                                     if s.get("state") == "running" and s.get("step", 0) > 120), None))
    os.kill(victim["pid"], signal.SIGKILL)
    output, _ = launcher.communicate(timeout=300)
    assert launcher.returncode != 0, output
    final = list(statuses(out).values())
    assert sorted(s["state"] for s in final) == ["done", "failed"], output
    failed = next(s for s in final if s["state"] == "failed")
    assert "SIGKILL" in failed["error"]
    assert "Traceback" not in output and "did not finish" in output


def ctrl_c_after_step(suite: Path, out: Path, step: int = 250, sig: signal.Signals = signal.SIGINT,
                      **popen) -> tuple[list[str], str]:
    """`rlpd run SUITE --out OUT` as a terminal would run it, Ctrl-C (SIGINT, or `sig`) once a run has passed
    `step`. Asserts the launcher exits 130; returns the command (to run it again) and the launcher's output."""
    cmd = [sys.executable, "-m", "rlpd_cli", "run", str(suite), "--out", str(out)]
    # A terminal's foreground command takes Ctrl-C; one started in the background by a shell script (pytest too,
    # under `nohup ... &`) inherits SIGINT ignored and would never see the signal this sends.
    popen.setdefault("preexec_fn", lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    launcher = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **popen)
    running = _wait_for(lambda: next((s for s in statuses(out).values() if s.get("step", 0) > step), None))
    # The worker is frozen from here until the launcher's stop request is pending on it, so the run cannot
    # finish in the time the signal takes to arrive (a warm tiny run does ~500 steps/s; on a loaded machine
    # the launcher can take longer than the rest of the run to pass the signal on).
    os.kill(running["pid"], signal.SIGSTOP)
    try:
        _wait_for(lambda: _stopped(running["pid"]), timeout=60, every=0.05)  # every thread, or one takes the signal
        launcher.send_signal(sig)
        _wait_for(lambda: _signal_pending(running["pid"], signal.SIGINT), timeout=60, every=0.05)
    finally:
        os.kill(running["pid"], signal.SIGCONT)
    output, _ = launcher.communicate(timeout=120)
    assert launcher.returncode == 130, output
    return cmd, output


def test_ctrl_c_interrupts_and_the_same_command_resumes(tmp_path, minari_store):
    out = tmp_path / "out"
    cmd, output = ctrl_c_after_step(tiny_suite(tmp_path, steps=1200), out)
    assert "Resume with the same command" in output
    (status,) = statuses(out).values()
    assert status["state"] == "interrupted"
    (rd,) = find_run_dirs(out)
    assert (rd.path / "checkpoint" / "loop.json").exists()
    stopped_at = json.loads((rd.path / "checkpoint" / "loop.json").read_text())["step"]
    assert stopped_at > 250

    resumed = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert rd.read_status()["state"] == "done"
    evals = pd.read_csv(rd.path / "eval.csv")
    assert list(evals["step"]) == [0, 150, 300, 450, 600, 750, 900, 1050, 1200]  # no gaps, no duplicates
    train = pd.read_csv(rd.path / "train.csv")
    assert train["step"].is_monotonic_increasing and train["step"].is_unique


def test_sigterm_to_a_background_launcher_stops_it_like_ctrl_c(tmp_path, minari_store):
    """`nohup rlpd run ... &` starts the launcher with SIGINT ignored, so only SIGTERM (`kill`) reaches it: it
    must checkpoint its workers and exit, not die and leave them training unsupervised."""
    out = tmp_path / "out"
    _, output = ctrl_c_after_step(tiny_suite(tmp_path, steps=1200), out, sig=signal.SIGTERM,
                                  preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    assert "Resume with the same command" in output and "Traceback" not in output
    (status,) = statuses(out).values()
    assert status["state"] == "interrupted"
    (rd,) = find_run_dirs(out)
    assert json.loads((rd.path / "checkpoint" / "loop.json").read_text())["step"] > 250
    with pytest.raises(ProcessLookupError):  # the worker stopped with the launcher
        os.kill(status["pid"], 0)


def test_a_signal_during_the_launchers_clean_up_still_leaves_every_run_resumable(tmp_path):
    """Ctrl-C twice, or `pkill` hitting the launcher as well as a wrapper that forwards the signal: a signal
    that lands while the launcher kills a straggler must not leave the run `running` with a dead pid."""
    from types import SimpleNamespace

    from rlpd_cli.launch import local
    from rlpd_cli.results import RunDir

    class SignalledOnWait:  # a worker that ignores SIGINT; the first wait() is interrupted by another signal
        def __init__(self):
            self.proc = subprocess.Popen([sys.executable, "-c", "import signal, time; "
                                          "signal.signal(signal.SIGINT, signal.SIG_IGN); print('ready', flush=True); "
                                          "time.sleep(60)"],
                                         start_new_session=True, stdout=subprocess.PIPE, text=True)
            assert self.proc.stdout.readline().strip() == "ready"  # its SIG_IGN is installed, however loaded the box
            self.pid, self.waits = self.proc.pid, 0

        def poll(self):
            return self.proc.poll()

        def wait(self):
            self.waits += 1
            if self.waits == 1:
                raise KeyboardInterrupt
            return self.proc.wait()

    runs = []
    for i in range(2):
        rd = RunDir(tmp_path / f"run{i}")
        rd.path.mkdir()
        proc = SignalledOnWait()
        rd.update_status(state="running", pid=proc.pid)
        runs.append(local._Active(SimpleNamespace(run_dir=rd), proc, i))
    view = SimpleNamespace(refresh=lambda: None)
    old_grace = local.GRACE_S
    local.GRACE_S = 0.5
    try:
        local._stop(runs, view)
    finally:
        local.GRACE_S = old_grace
    for item in runs:
        # killed, and its clean-up went on after the signal: a second wait(), or (on a loaded box) the SIGKILL had
        # already landed when the retry polled
        assert item.proc.poll() is not None and item.proc.waits >= 1
        assert item.run.run_dir.read_status()["state"] == "interrupted"


def test_a_signal_to_the_worker_alone_is_an_interruption_not_a_failure(tmp_path, minari_store):
    """SIGINT to a worker (not to the launcher: `kill -INT <pid>` from status.json, a preempting scheduler) stops
    that run at a checkpoint; the launcher says it was interrupted and how to resume, and exits 130."""
    out = tmp_path / "out"
    launcher = subprocess.Popen([sys.executable, "-m", "rlpd_cli", "run", str(tiny_suite(tmp_path, steps=1200)),
                                 "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    victim = _wait_for(lambda: next((s for s in statuses(out).values()
                                     if s.get("state") == "running" and s.get("step", 0) > 250), None))
    os.kill(victim["pid"], signal.SIGINT)
    output, _ = launcher.communicate(timeout=120)
    assert launcher.returncode == 130, output
    assert "1 run(s) interrupted" in output and "Resume with the same command" in output
    assert "did not finish" not in output and "Traceback" not in output
    (status,) = statuses(out).values()
    assert status["state"] == "interrupted"


def test_diverging_run_is_recorded_with_its_step(tmp_path, minari_store):
    out = tmp_path / "out"
    suite = tiny_suite(tmp_path, steps=400, task="{name: pointmaze-umaze, reward_scale: 1.0e+38}")
    result = rlpd("run", str(suite), "--out", str(out))
    assert result.returncode != 0
    (status,) = statuses(out).values()
    assert status["state"] == "diverged" and 100 < status["diverged_step"] <= 400
    assert "diverged" in result.stdout and "Traceback" not in result.stdout + result.stderr


@pytest.mark.parametrize("content, expected", [
    ("name: x\ntasks: [pointmaze-umaze]\nbudgett: {}\n", ":3: budgett: unknown key 'budgett'; did you mean 'budget'"),
    ("name: x\ntasks: [hoper-medium]\n", "unknown task 'hoper-medium'"),
    ("name: x\ntasks: [pointmaze-umaze]\nagent: {utd: 0}\n", ":3: agent.utd"),
])
def test_user_errors_are_one_clear_message_without_traceback(tmp_path, content, expected):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    for command in ("run", "validate"):
        result = rlpd(command, str(path), "--out", str(tmp_path)) if command == "run" else rlpd(command, str(path))
        assert result.returncode == 2, result.stderr
        assert expected in result.stderr
        assert "Traceback" not in result.stderr + result.stdout


def test_missing_suite_file_and_missing_dataset_are_clear(tmp_path, minari_store):
    result = rlpd("run", str(tmp_path / "nope.yaml"))
    assert result.returncode == 2 and "no such suite file" in result.stderr and "Traceback" not in result.stderr
    suite = tmp_path / "s.yaml"
    suite.write_text("name: s\ntasks: [antmaze-umaze]\n")
    result = rlpd("run", str(suite), "--out", str(tmp_path / "out"))
    assert result.returncode != 0
    assert "rlpd data download D4RL/antmaze/umaze-v1" in result.stderr
    assert "Traceback" not in result.stderr
    assert not list(find_run_dirs(tmp_path / "out"))


def _stopped(pid: int) -> bool:
    """Whether every thread of process `pid` is stopped (state T in /proc), or the process is gone."""
    try:
        return all(stat.read_text().rsplit(")", 1)[1].split()[0] in "tT"
                   for stat in Path(f"/proc/{pid}/task").glob("*/stat"))
    except FileNotFoundError:
        return True


def _signal_pending(pid: int, sig: signal.Signals) -> bool:
    """Whether `sig` waits to be delivered to process `pid` (a stopped one keeps it pending): /proc's masks."""
    try:
        fields = dict(line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines())
    except FileNotFoundError:
        return True  # it is gone: nothing to wait for
    bit = 1 << (int(sig) - 1)
    return any(int(fields[key], 16) & bit for key in ("SigPnd", "ShdPnd"))


def _wait_for(probe, timeout: float = 240.0, every: float = 0.2):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = probe()
        if value:
            return value
        time.sleep(every)
    raise AssertionError("timed out waiting")


def test_stop_request_checkpoints_a_valid_agent_at_a_safe_point(tmp_path, minari_store):
    from rlpd_cli import agents, train
    from rlpd_cli.plan import plan_suite
    from rlpd_cli.specs import load_suite

    (run,) = plan_suite(load_suite(tiny_suite(tmp_path)), tmp_path / "out")
    run.run_dir.write_spec(run.spec)
    train.request_stop()  # what the worker's SIGINT/SIGTERM handler does
    try:
        with pytest.raises(KeyboardInterrupt):
            train.run(run.spec, run.run_dir)
    finally:
        train._stop_requested.clear()
    meta = json.loads((run.run_dir.checkpoint_dir / "loop.json").read_text())
    assert meta["step"] == 0
    template = agents.create_agent(run.spec.agent, 8, 2, seed=1)
    restored = agents.load_agent(template, run.run_dir.checkpoint_dir / "agent.msgpack")
    assert int(restored.step) == 0


def test_csv_log_appends_in_the_files_own_columns(tmp_path):
    """A run started before train.csv gained columns resumes into a consistent file (issue 10 added some)."""
    from rlpd_cli.results import CsvLog

    path = tmp_path / "train.csv"
    path.write_text("step,critic_loss,q_max\n100,1.5,0.25\n200,1.0,0.5\n")
    log = CsvLog(path, ["step", "critic_loss", "q_max", "online_return"])
    log.append({"step": 300, "critic_loss": 0.5, "q_max": 0.75, "online_return": -3.0})
    log.truncate_after(200)
    log.append({"step": 300, "critic_loss": 0.4, "q_max": 0.7, "online_return": -3.0})
    frame = pd.read_csv(path)
    assert list(frame.columns) == ["step", "critic_loss", "q_max"]
    assert frame["step"].tolist() == [100, 200, 300] and frame["q_max"].tolist() == [0.25, 0.5, 0.7]
    fresh = CsvLog(tmp_path / "new.csv", ["step", "online_return"])
    fresh.append({"step": 1, "online_return": -2.0})
    assert list(pd.read_csv(tmp_path / "new.csv").columns) == ["step", "online_return"]


def test_verdict_says_whether_the_best_variants_ci_is_clear_of_the_others(tmp_path):
    from rlpd_cli.plan import PlannedRun
    from rlpd_cli.report.verdict import verdict
    from tests.runs_util import finished, write_run

    finals = {"rlpd": [100, 90, 100, 80, 100], "online": [0, 10, 0, 0, 0], "sacfd": [0, 100, 0, 90, 0]}
    runs = []
    for variant, scores in finals.items():
        for seed, score in enumerate(scores):
            rd = write_run(tmp_path, "s", "pointmaze-medium", variant, seed, [0, 500, 1000], [0.0, 50.0, score])
            runs.append(PlannedRun(rd.read_spec(), rd))
    scores, sentences = verdict(finished(runs))
    by = {s.variant: s for s in scores}
    assert by["rlpd"].iqm == pytest.approx(np.mean([90, 100, 100])) and by["rlpd"].n == 5
    assert by["online"].hi < by["rlpd"].lo
    assert len(sentences) == 1 and "overlaps sacfd" in sentences[0]
    clear, _ = verdict(finished([r for r in runs if r.spec.variant != "sacfd"]))
    assert verdict(finished([r for r in runs if r.spec.variant != "sacfd"]))[1] == [
        "pointmaze-medium: rlpd beats online (its 95 % CI lies above theirs, 5 seeds)"]
    assert len(clear) == 2


def test_a_rerun_after_the_launcher_was_sigkilled_says_the_run_is_still_running_and_can_wait_for_it(
        tmp_path, minari_store):
    """A launcher killed outright (SIGKILL: the OOM killer, a closed `nohup` terminal, a preemption) cannot stop
    its workers: they outlive it and train on (by design: nothing is lost). The same command again used to
    print `skipped (already done) 1` and exit 0 while the run was at step ~7k of 20k; it must name the pid and
    the step and exit 3, never count the run done, and with --wait follow it to its end."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "rlpd_cli", "run", str(tiny_suite(tmp_path, steps=2400)), "--out", str(out)]
    launcher = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    running = _wait_for(lambda: next((s for s in statuses(out).values()
                                      if s.get("state") == "running" and s.get("step", 0) > 150), None))
    launcher.kill()
    launcher.wait()
    (rd,) = find_run_dirs(out)
    assert rd.is_locked()  # its worker lives on

    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env={**os.environ, "COLUMNS": "200"})
    assert rerun.returncode == 3, rerun.stdout + rerun.stderr
    text = " ".join(rerun.stdout.split())
    assert "1 run still running in another process, not done" in text and f"pid {running['pid']}" in text
    assert "/ 2,400)" in text and "rerun with --wait" in text and "rlpd status" in text
    assert "skipped (already done)" not in text and "Verdict" not in text and "Traceback" not in rerun.stderr
    status = rd.read_status()
    if status["state"] == "running":  # (a fast machine may have finished it meanwhile)
        assert 150 < status["step"] < 2400 and rd.is_locked()

    waited = subprocess.run([*cmd, "--wait"], capture_output=True, text=True, timeout=600)
    assert waited.returncode == 0, waited.stdout + waited.stderr
    assert rd.read_status()["state"] == "done" and not rd.is_locked()
    assert list(pd.read_csv(rd.path / "eval.csv")["step"]) == list(range(0, 2401, 150))


def test_waiting_for_a_run_whose_other_worker_dies_records_it_failed_so_a_rerun_resumes_it(tmp_path, minari_store):
    """`--wait` on a run whose worker (not this launcher's) then dies without recording a result: it is failed,
    with why, so the next command resumes it from its checkpoint instead of leaving it `running` forever."""
    from rlpd_cli.launch import launch

    suite = api.load_suite(tiny_suite(tmp_path, steps=200))
    (run,) = api.plan(suite, tmp_path / "out")
    run.run_dir.write_spec(run.spec)
    run.run_dir.update_status(state="running", step=120, total_steps=200, pid=999_999)
    holder = subprocess.Popen([sys.executable, "-c", "import fcntl, sys, time; f = open(sys.argv[1], 'ab'); "
                               "fcntl.flock(f, fcntl.LOCK_EX); print('locked', flush=True); time.sleep(3)",
                               str(run.run_dir.path / ".lock")], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "locked"
    started = []
    result = launch([run], lambda todo, view: started.extend(todo) or True, console=Console(file=io.StringIO()),
                    wait=True)
    holder.wait()
    assert started == [] and result.found_running == [run]
    assert result.count("failed") == 1 and not result.ok
    assert "ended without recording a result" in run.run_dir.read_status()["error"]


def test_finding_run_dirs_never_fails_while_checkpoints_are_renamed(tmp_path):
    """A save renames checkpoint.tmp into place while `rlpd status` / `report` walk the tree: the walk used to
    descend into it and raise FileNotFoundError (5 in 178k scans; once a failed full test suite)."""
    import shutil
    import threading

    from rlpd_cli.results import find_run_dirs

    run = tmp_path / "s" / "t" / "v" / "seed_0-abc"
    run.mkdir(parents=True)
    (run / "run.json").write_text("{}")
    stop = threading.Event()

    def save_forever() -> None:  # what Checkpoint.save does, as fast as it can
        while not stop.is_set():
            tmp = run / "checkpoint.tmp"
            (tmp / "deeper").mkdir(parents=True)
            (tmp / "loop.json").write_text("{}")
            shutil.rmtree(run / "checkpoint.prev", ignore_errors=True)
            if (run / "checkpoint").exists():
                os.replace(run / "checkpoint", run / "checkpoint.prev")
            os.replace(tmp, run / "checkpoint")

    saver = threading.Thread(target=save_forever)
    saver.start()
    try:
        for _ in range(3000):  # the old rglob failed about 20 times in 3000 scans of this tree
            assert [rd.path for rd in find_run_dirs(tmp_path)] == [run]
    finally:
        stop.set()
        saver.join()
    assert [rd.path for rd in find_run_dirs(run)] == [run]  # a run dir itself
    assert list(find_run_dirs(tmp_path / "gone")) == []


def test_status_and_results_never_fail_while_a_real_run_saves_continuously(tmp_path, minari_store):
    """The same, against a real worker checkpointing every 5 env steps: status, status --watch, report and the
    Python API read the tree all the way through the run."""
    from rlpd_cli import api

    # 600 steps: the saving window (steps 100-600) outlasts a dozen scans even when another test process (xdist)
    # shares the cores and the programs come from the compile cache; with 300 it once saw only 9
    path = tiny_suite(tmp_path, steps=600)
    path.write_text(path.read_text().replace("checkpoint_every: 100", "checkpoint_every: 5"))
    out = tmp_path / "out"
    launcher = subprocess.Popen([sys.executable, "-m", "rlpd_cli", "run", str(path), "--out", str(out)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    scans = while_saving = 0
    try:
        while launcher.poll() is None:
            if not out.exists() or not list(find_run_dirs(out)):
                time.sleep(0.05)
                continue
            (row,) = api.status(out)
            if row["step"] > 0:
                api.load_results(out)
            scans += 1
            while_saving += row["state"] == "running" and row["step"] > 100  # saves every 5 steps from here
    finally:
        output, _ = launcher.communicate(timeout=300)
    assert launcher.returncode == 0, output
    assert while_saving > 10, (scans, while_saving)
    ((_, status),) = statuses(out).items()
    assert status["state"] == "done"
