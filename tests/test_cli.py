"""The informational commands and `rlpd data ...` through the real CLI process: output and exit codes."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from rlpd_cli.results import find_run_dirs
from tests.test_runner import rlpd


def test_tasks_lists_every_paper_task_with_local_availability(minari_store):
    result = rlpd("tasks", env={"COLUMNS": "200"})
    assert result.returncode == 0, result.stderr
    for name in ("antmaze-large-diverse", "pen-binary", "door-binary", "relocate-binary", "hopper-medium-replay",
                 "walker2d-medium-expert", "pointmaze-umaze", "pointmaze-umaze-expert"):
        assert name in result.stdout
    line = next(ln for ln in result.stdout.splitlines() if "pointmaze-umaze " in ln)
    assert "yes" in line  # generated into the test store by the fixture
    assert "yes" not in next(ln for ln in result.stdout.splitlines() if "antmaze-umaze " in ln)


def test_data_list_generate_and_offline_download(own_minari_store):
    listed = rlpd("data", "list", env={"COLUMNS": "250"})
    assert listed.returncode == 0 and "rlpd/pointmaze-umaze-diverse-v0" in listed.stdout
    generated = rlpd("data", "generate", "pointmaze-umaze-expert")
    assert generated.returncode == 0 and "rlpd/pointmaze-umaze-expert-v0" in generated.stdout
    assert (own_minari_store / "rlpd" / "pointmaze-umaze-expert-v0" / "data" / "main_data.hdf5").exists()
    download = rlpd("data", "download", "D4RL/antmaze/umaze-v1")
    assert download.returncode != 0 and "Traceback" not in download.stderr
    assert "D4RL/antmaze/umaze-v1" in download.stderr and "rlpd[download]" in download.stderr
    missing = rlpd("data", "import", "/nonexistent/dataset")
    assert missing.returncode != 0 and "no such file" in missing.stderr and "Traceback" not in missing.stderr


def test_config_and_factors_document_every_field_and_factor():
    config = rlpd("config", env={"COLUMNS": "250"})
    assert config.returncode == 0
    for field in ("ensemble_size", "num_min_qs", "utd", "critic_layer_norm", "offline_ratio", "backup_entropy"):
        assert field in config.stdout
    assert "preset: antmaze" in config.stdout and "algo: sacfd" in config.stdout
    factors = rlpd("factors", env={"COLUMNS": "250"})
    assert factors.returncode == 0
    for name in ("layernorm", "cdq", "entropy", "depth", "sampling", "ensemble", "utd", "regularization", "buffer"):
        assert name in factors.stdout


def test_status_and_report_on_an_empty_dir_are_clear(tmp_path):
    for command in ("status", "report"):
        result = rlpd(command, str(tmp_path))
        assert result.returncode != 0 and "Traceback" not in result.stderr
        assert "rlpd run suites/quickstart.yaml" in result.stderr


def test_ablate_defaults_to_the_quickstart_and_expands_grids(tmp_path):
    result = rlpd("ablate", "--factor", "layernorm", "--dry-run", "--out", str(tmp_path), env={"COLUMNS": "250"})
    assert result.returncode == 0, result.stderr
    assert "Suite quickstart" in result.stdout and "layernorm=on" in result.stdout and "layernorm=off" in result.stdout
    assert not any(tmp_path.iterdir())
    grid = rlpd("ablate", "--factor", "cdq", "--factor", "entropy", "--seeds", "1", "--dry-run", "--out",
                str(tmp_path), env={"COLUMNS": "250"})
    assert grid.returncode == 0, grid.stderr
    assert "4 planned run(s)" in grid.stdout
    picked = rlpd("ablate", "--factor", "layernorm", "--seeds", "3-4", "--dry-run", "--out", str(tmp_path),
                  env={"COLUMNS": "250"})
    assert picked.returncode == 0 and "4 planned run(s)" in picked.stdout, picked.stderr
    rows = [ln.split("│") for ln in picked.stdout.splitlines() if "layernorm=" in ln and "│" in ln]
    assert sorted({row[3].strip() for row in rows}) == ["3", "4"]
    backwards = rlpd("ablate", "--factor", "layernorm", "--seeds", "4-2", "--dry-run", "--out", str(tmp_path))
    assert backwards.returncode == 2 and "--seeds 4-2" in backwards.stderr and "Traceback" not in backwards.stderr
    bad = rlpd("ablate", "--factor", "layernorn", "--dry-run")
    assert bad.returncode == 2 and "layernorm" in bad.stderr and "Traceback" not in bad.stderr


def test_ablate_runs_record_factor_levels_in_run_json(tmp_path, minari_store):
    from rlpd_cli.results import find_run_dirs
    from tests.test_runner import tiny_suite

    out = tmp_path / "out"
    suite = tiny_suite(tmp_path, steps=150)
    result = rlpd("ablate", "--factor", "sampling", "--levels", "0,1", "--suite", str(suite), "--out", str(out))
    assert result.returncode == 0, result.stdout + result.stderr
    runs = {rd.read_spec().variant: rd.read_spec() for rd in find_run_dirs(out)}
    assert set(runs) == {"sampling=0", "sampling=1.0"}
    ratios = sorted((spec.factors["sampling"], spec.agent.offline_ratio) for spec in runs.values())
    assert [r for _, r in ratios] == [0.0, 1.0]
    assert all(rd.read_status()["state"] == "done" for rd in find_run_dirs(out))


# -- one CLI convention (issue 27) -----------------------------------------------------------------------
QUICKSTART = str(Path(__file__).resolve().parent.parent / "suites" / "quickstart.yaml")


def cli(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    """`rlpd ARGS` in this process, through cli.main (its argument handling, error lines and exit codes)."""
    import signal

    from rlpd_cli import cli as cli_module

    monkeypatch.setattr(sys, "argv", ["rlpd", *args])
    monkeypatch.setitem(cli_module._debug, "on", False)
    previous = signal.getsignal(signal.SIGTERM)
    try:
        with pytest.raises(SystemExit) as stopped:
            cli_module.main()
    finally:
        signal.signal(signal.SIGTERM, previous)
    captured = capsys.readouterr()
    code = stopped.value.code
    return (0 if code is None else code), captured.out, captured.err


@pytest.mark.parametrize("args, message", [
    (("report", "{missing}"), "no such directory"),
    (("report", "{empty}"), "no run directories found"),
    (("status", "{empty}"), "no run directories found"),
    (("report", "{empty}", "--format", "xml"), "--format 'xml'"),
    (("report", "{empty}", "--formats", "jpg"), "unknown figure format 'jpg'"),
    (("report", "{empty}", "--figures", "png,gif"), "unknown figure format 'gif'"),
    (("report", "{empty}", "--label", "no-equals-sign"), "expected VARIANT=NAME"),
    (("tasks", "--format", "xml"), "--format 'xml'"),
    (("factors", "--format", "yaml"), "--format 'yaml'"),
    (("doctor", "--format", "xml"), "expected text or json"),
    (("run", QUICKSTART, "--backend", "nosuch", "--dry-run"), "--backend 'nosuch': expected one of local, ray, slurm"),
    (("run", QUICKSTART, "--workers", "0", "--dry-run"), "--workers 0: need at least one worker"),
    (("ablate", "--factor", "layernorm", "--backend", "sllurm", "--dry-run"), "did you mean --backend slurm"),
    (("ablate", QUICKSTART, "--suite", "{missing}", "--factor", "cdq", "--dry-run"), "two suites given"),
    (("run", "{missing}"), "no such suite file"),
    (("validate", "{empty}"), "no *.yaml suite files"),
    (("data", "generate", "no-such-dataset"), "no embedded dataset named 'no-such-dataset'"),
    (("data", "import", "{missing}"), "no such file or directory"),
    (("data", "train-behaviour", "no-such-body", "--steps", "1"), "no behaviour body named"),
])
def test_every_usage_error_exits_2_with_one_red_line_and_a_hint(tmp_path, monkeypatch, capsys, args, message):
    (tmp_path / "empty").mkdir()
    args = tuple(a.format(missing=tmp_path / "missing", empty=tmp_path / "empty") for a in args)
    code, out, err = cli(monkeypatch, capsys, *args)
    assert code == 2, (code, out, err)
    assert message in err and "Traceback" not in err + out
    assert err.startswith("error: ") and "hint:" in err


def test_a_typo_in_an_option_is_a_usage_error_too(tmp_path):
    result = rlpd("run", QUICKSTART, "--dry-runn")
    assert result.returncode == 2 and "No such option" in result.stderr and "Traceback" not in result.stderr


def test_a_bad_backend_or_worker_count_is_rejected_before_any_dataset_is_generated(tmp_path, store, monkeypatch,
                                                                                  capsys):
    from tests.test_runner import tiny_suite

    suite = tiny_suite(tmp_path, steps=150)  # pointmaze-umaze: embedded, generated on a run's first start
    out = tmp_path / "out"
    for bad in (("--backend", "nosuch"), ("--workers", "0")):
        code, _, err = cli(monkeypatch, capsys, "run", str(suite), "--out", str(out), *bad)
        assert code == 2 and bad[0] in err, err
        assert not (tmp_path / "minari").exists(), "a dataset was generated before the launch was checked"
        assert not out.exists()
    code, _, err = cli(monkeypatch, capsys, "ablate", str(suite), "--factor", "layernorm", "--out", str(out),
                       "--backend", "nosuch")
    assert code == 2 and not (tmp_path / "minari").exists() and not out.exists(), err


def test_debug_works_after_the_command_as_before_it(tmp_path, monkeypatch, capsys):
    plain = cli(monkeypatch, capsys, "run", QUICKSTART, "--backend", "nosuch", "--dry-run")
    after = cli(monkeypatch, capsys, "run", QUICKSTART, "--backend", "nosuch", "--dry-run", "--debug")
    before = cli(monkeypatch, capsys, "--debug", "run", QUICKSTART, "--backend", "nosuch", "--dry-run")
    assert plain[0] == after[0] == before[0] == 2
    assert "Traceback" not in plain[2]
    for _, _, err in (after, before):
        assert "Traceback" in err and "UsageError" in err and "error: --backend 'nosuch'" in err
    # after `--`, --debug is an argument, not the flag
    from rlpd_cli.cli import _debug_anywhere

    assert _debug_anywhere(["run", "s.yaml", "--", "--debug"]) == ["run", "s.yaml", "--", "--debug"]
    assert _debug_anywhere(["run", "--debug", "s.yaml"]) == ["--debug", "run", "s.yaml"]


def test_validate_checks_every_suite_in_a_directory(tmp_path, monkeypatch, capsys):
    suites = tmp_path / "suites"
    suites.mkdir()
    (suites / "a.yaml").write_text("name: a\ntasks: [pointmaze-umaze]\n")
    (suites / "b.yml").write_text("name: b\nseeds: 3\ntasks: [pointmaze-umaze]\n")
    (suites / "notes.txt").write_text("not a suite\n")
    code, out, err = cli(monkeypatch, capsys, "validate", str(suites))
    assert code == 0, err
    assert "ok " in out and "a.yaml" in out and "b.yml" in out and "2 of 2 suite(s) valid" in out
    (suites / "c.yaml").write_text("name: c\ntasks: [pointmaze-umaze]\nbudgett: {}\n")
    code, out, err = cli(monkeypatch, capsys, "validate", str(suites))
    assert code == 2 and "2 of 3 suite(s) valid" in out
    assert "c.yaml:3: budgett" in err and "Traceback" not in err
    shipped = Path(QUICKSTART).parent
    code, out, err = cli(monkeypatch, capsys, "validate", str(shipped))
    n = len([p for p in shipped.iterdir() if p.suffix in (".yaml", ".yml")])
    assert code == 0 and f"{n} of {n} suite(s) valid" in out, err


def test_help_shows_flags_without_a_value_lists_by_what_they_take_and_the_backends(monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    for command in (("run",), ("ablate",), ("report",), ("status",), ("data", "generate"), ("doctor",)):
        text = rlpd(*command, "--help").stdout
        assert "<bool>" not in text and "<list[str]>" not in text, (command, text)
    run_help = rlpd("run", "--help").stdout
    assert "local|ray|slurm" in run_help and "FIELD=VALUE" in run_help and "--wait" in run_help
    assert "3 runs still running in another process" in " ".join(run_help.split())
    assert "[SUITE]" in rlpd("ablate", "--help").stdout
    report_help = rlpd("report", "--help").stdout
    assert "--figures" in report_help and "--formats" not in report_help  # the old name still works, unlisted
    assert "'.[download]'" in rlpd("data", "download", "--help").stdout
    assert "--seed" in (seed := rlpd("data", "train-behaviour", "--help").stdout) and "same seed" in seed
    assert "unfinished" not in rlpd("validate", "--help").stdout and "every suite given is valid" in " ".join(
        rlpd("validate", "--help").stdout.split())


def test_a_command_description_is_wrapped_by_the_terminal_not_by_the_source(monkeypatch):
    for width in (80, 100):
        monkeypatch.setenv("COLUMNS", str(width))
        lines = rlpd("data", "generate", "--help").stdout.splitlines()
        start = next(i for i, ln in enumerate(lines) if "PointMaze: a scripted expert" in ln)
        para = []
        for ln in lines[start:]:
            if not ln.strip():
                break
            para.append(ln.rstrip())
        assert len(para) >= 3
        assert all(len(ln) >= width - 25 for ln in para[:-1]), (width, para)  # filled, not cut at source breaks


def test_factors_and_config_read_as_a_user_needs(monkeypatch, capsys):
    import io

    from rich.console import Console

    from rlpd_cli.ablations import factor_table
    from rlpd_cli.output import emit

    rows = factor_table()
    assert "default_levels" not in rows[0]
    terminal = Console(file=io.StringIO(), force_terminal=True, width=100, color_system=None)
    emit(terminal, rows, "table", title="factors")
    text = terminal.file.getvalue()
    for word in ("backup_entropy=true", "critic_layer_norm=false", "offline_ratio=0.25"):
        assert word in text, f"{word} is broken across lines in a 100-column terminal"
    code, out, _ = cli(monkeypatch, capsys, "config")
    assert code == 0 and "ALGO_PRESETS" not in out
    assert "Budget fields: budget.<field>" in out and "checkpoint_every" in out and "eval_episodes" in out
    code, out, _ = cli(monkeypatch, capsys, "config", "--format", "json")
    config = json.loads(out)
    assert {f["field"] for f in config["budget"]} >= {"steps", "eval_every", "start_training"}
    assert "ensemble_size" in {f["field"] for f in config["fields"]}


# -- a dry run that tells the truth -----------------------------------------------------------------------
def test_dry_run_shows_per_task_whether_its_data_is_local_generated_or_missing(tmp_path, store):
    from tests.test_runner import tiny_suite

    suite = tiny_suite(tmp_path, variants="rlpd: {}\n  online: {algo: online}")
    out = tmp_path / "out"
    embedded = rlpd("run", str(suite), "--out", str(out), "--dry-run", env={"COLUMNS": "250"})
    assert embedded.returncode == 0, embedded.stderr
    rows = {ln.split("│")[2].strip(): ln for ln in embedded.stdout.splitlines()
            if "pointmaze-umaze" in ln and "│" in ln}
    assert "generated on first run" in rows["rlpd"] and "not used" in rows["online"]
    assert "rlpd data generate pointmaze-umaze" in embedded.stdout
    antmaze = tmp_path / "antmaze.yaml"
    antmaze.write_text("name: am\ntasks: [antmaze-umaze]\n")
    missing = rlpd("run", str(antmaze), "--out", str(out), "--dry-run", env={"COLUMNS": "250"})
    assert missing.returncode == 0, missing.stderr
    assert "missing" in next(ln for ln in missing.stdout.splitlines() if "antmaze-umaze" in ln and "│" in ln)
    assert "add --download" in missing.stdout and "rlpd data download D4RL/antmaze/umaze-v1" in missing.stdout
    fetched = rlpd("run", str(antmaze), "--out", str(out), "--dry-run", "--download", env={"COLUMNS": "250"})
    assert "downloaded first (--download)" in fetched.stdout
    assert not out.exists() and not (tmp_path / "minari").exists()  # a dry run writes nothing


def test_dry_run_shows_a_local_dataset_as_local(tmp_path, minari_store):
    from tests.test_runner import tiny_suite

    result = rlpd("run", str(tiny_suite(tmp_path)), "--out", str(tmp_path / "out"), "--dry-run",
                  env={"COLUMNS": "250"})
    line = next(ln for ln in result.stdout.splitlines() if "pointmaze-umaze" in ln and "│" in ln)
    assert "│ local" in line and "new" in line, result.stdout


# -- ablations get their own folder; a run id that finished is reused, not trained again --------------------
def finished_run(suite: Path, out: Path, variant: str = "rlpd", seed: int = 0, wall_time_s: float = 30.0):
    """The suite's planned run of `variant` and `seed`, written as a finished run dir (as a worker leaves it)."""
    from rlpd_cli import api

    run = next(r for r in api.plan(suite, out) if r.spec.variant == variant and r.spec.seed == seed)
    run.run_dir.write_spec(run.spec)
    for step, score in ((0, 0.0), (150, 40.0)):
        run.run_dir.eval_log().append({"step": step, "normalized_score": score, "episode_return": score})
    run.run_dir.update_status(state="done", step=150, total_steps=150, wall_time_s=wall_time_s)
    return run.run_dir


def test_an_ablation_has_its_own_folder_and_reuses_the_suites_finished_run(tmp_path, minari_store):
    """`rlpd ablate` used to write into the suite's folder (its report then mixed the ablation into the main
    comparison) and trained layernorm=on again, though it is the suite's rlpd run (the same run id)."""
    from tests.test_runner import tiny_suite

    out = tmp_path / "out"
    suite = tiny_suite(tmp_path, steps=150)
    base = finished_run(suite, out)
    base_mtime = (base.path / "eval.csv").stat().st_mtime

    plan = rlpd("ablate", str(suite), "--factor", "layernorm", "--out", str(out), "--dry-run", "--seeds", "2",
                env={"COLUMNS": "250"})
    assert plan.returncode == 0, plan.stderr
    on0 = next(ln for ln in plan.stdout.splitlines() if "layernorm=on" in ln and "seed_0" in ln)
    assert f"reuse tiny/pointmaze-umaze/rlpd/{base.path.name}" in on0
    assert f"run dirs are relative to {out / 'ablations' / 'layernorm' / 'tiny'}" in plan.stdout
    on1 = next(ln for ln in plan.stdout.splitlines() if "layernorm=on" in ln and "seed_1" in ln)
    assert "│ new" in on1 and "~0:30" in on1  # measured on the finished run of the same config: 30 s / 150 steps
    assert "estimated: ~0:30 of worker time for 1 of 3 run(s)" in plan.stdout

    ablation = rlpd("ablate", str(suite), "--factor", "layernorm", "--levels", "on", "--out", str(out))  # positional
    assert ablation.returncode == 0, ablation.stdout + ablation.stderr
    assert "1 run(s) reused" in ablation.stdout and "Running" not in ablation.stdout  # nothing trained
    assert f"rlpd report {out / 'ablations' / 'layernorm' / 'tiny'}" in ablation.stdout
    (on,) = find_run_dirs(out / "ablations")
    assert on.path == out / "ablations" / "layernorm" / "tiny" / "pointmaze-umaze" / "layernorm=on" / base.path.name
    assert on.read_spec().variant == "layernorm=on" and on.read_spec().factors == {"layernorm": "on"}
    assert on.read_status()["state"] == "done" and on.read_status()["reused_from"] == str(base.path.resolve())
    assert (on.path / "eval.csv").read_text() == (base.path / "eval.csv").read_text()
    assert (base.path / "eval.csv").stat().st_mtime == base_mtime and not (on.path / ".lock").exists()

    from rlpd_cli.report.collect import collect  # what `rlpd report DIR` reads (its figures are slow to draw)

    main = collect(out / "tiny").evals
    assert set(main["variant"]) == {"rlpd"}  # the suite's folder no longer mixes the ablation in
    ablated = collect(out / "ablations" / "layernorm").evals
    assert set(ablated["variant"]) == {"layernorm=on"} and set(ablated["layernorm"]) == {"on"}
    assert ablated["normalized_score"].tolist() == main["normalized_score"].tolist()  # the same numbers

    again = rlpd("ablate", "--suite", str(suite), "--factor", "layernorm", "--levels", "on", "--out", str(out))
    assert again.returncode == 0 and "1 finished run(s) skipped" in again.stdout, again.stdout  # --suite works
    # and the other way round: the suite's run, gone from its folder, comes back from the ablation's
    import shutil

    shutil.rmtree(base.path)
    rerun = rlpd("run", str(suite), "--out", str(out))
    assert rerun.returncode == 0 and "1 run(s) reused" in rerun.stdout, rerun.stdout + rerun.stderr
    assert (base.path / "eval.csv").read_text() == (on.path / "eval.csv").read_text()
