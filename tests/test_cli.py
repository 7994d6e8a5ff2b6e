"""The informational commands and `rlpd data ...` through the real CLI process: output and exit codes."""

from __future__ import annotations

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


def test_data_list_generate_and_offline_download(minari_store):
    listed = rlpd("data", "list", env={"COLUMNS": "250"})
    assert listed.returncode == 0 and "rlpd/pointmaze-umaze-diverse-v0" in listed.stdout
    generated = rlpd("data", "generate", "pointmaze-umaze-expert")
    assert generated.returncode == 0 and "rlpd/pointmaze-umaze-expert-v0" in generated.stdout
    assert (minari_store / "rlpd" / "pointmaze-umaze-expert-v0" / "data" / "main_data.hdf5").exists()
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
