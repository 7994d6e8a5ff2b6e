"""`rlpd doctor`: one line per check, exit 0/1, and JSON for scripts (issue 27)."""

from __future__ import annotations

import json

from rlpd_cli import doctor
from tests.test_runner import rlpd

NAMES = {"python", "packages", "cpu", "jax", "cuda", "mujoco", "mujoco-gl", "datasets", "quickstart-data",
         "compile-cache", *(f"extra:{e}" for e in ("ray", "slurm", "wandb", "tensorboard", "video", "download"))}


def test_doctor_says_in_one_line_per_check_whether_the_quickstart_can_run(tmp_path, minari_store):
    text = rlpd("doctor", env={"RLPD_COMPILE_CACHE": str(tmp_path / "xla")})
    assert text.returncode == 0, text.stdout + text.stderr
    lines = [ln for ln in text.stdout.splitlines() if ln[:4] in ("ok  ", "warn", "FAIL")]
    assert {ln.split()[1] for ln in lines} == NAMES
    assert "The quickstart can run on this machine" in text.stdout and "Traceback" not in text.stderr
    jax_line = next(ln for ln in lines if ln.split()[1] == "jax")
    assert "backend cpu" in jax_line or "backend gpu" in jax_line
    assert str(minari_store) in next(ln for ln in lines if ln.split()[1] == "datasets")
    assert "pointmaze-medium" in next(ln for ln in lines if ln.split()[1] == "quickstart-data")

    as_json = rlpd("doctor", "--format", "json", env={"RLPD_COMPILE_CACHE": str(tmp_path / "xla")})
    assert as_json.returncode == 0, as_json.stderr
    report = json.loads(as_json.stdout)
    assert report["ok"] is True and {c["name"] for c in report["checks"]} == NAMES
    assert all(c["status"] in ("ok", "warn") and c["detail"] for c in report["checks"])
    by = {c["name"]: c for c in report["checks"]}
    assert by["extra:ray"]["status"] == "ok"  # the test extra installs ray, submitit, wandb, tensorboardX, imageio
    assert by["mujoco"]["status"] == "ok" and by["packages"]["status"] == "ok"


def test_doctor_fails_with_exit_1_when_the_dataset_store_cannot_be_written(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    result = rlpd("doctor", "--format", "json", env={"MINARI_DATASETS_PATH": str(blocker / "store")})
    assert result.returncode == 1, result.stdout + result.stderr
    report = json.loads(result.stdout)
    datasets = next(c for c in report["checks"] if c["name"] == "datasets")
    assert report["ok"] is False and datasets["status"] == "fail" and "MINARI_DATASETS_PATH" in datasets["hint"]


def test_the_gl_check_renders_a_real_frame_and_names_a_backend_that_works(monkeypatch):
    ok, why = doctor.render_frame("no-such-gl-backend")
    assert not ok and why  # rendered for real, in a subprocess: an unknown backend cannot render
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    check = doctor.check_gl(render=lambda backend: (backend == "osmesa", f"{backend}: no display"))
    assert check.status == "warn" and "glfw: no display" in check.detail
    assert check.hint == "export MUJOCO_GL=osmesa (it renders here)"
    assert doctor.check_gl(render=lambda backend: (True, "")).status == "ok"


def test_an_extra_that_does_not_import_is_a_warning_with_its_install_command(monkeypatch):
    monkeypatch.setitem(doctor.EXTRAS, "ray", (("no_such_module_for_rlpd_doctor",), "--backend ray"))
    check = doctor.check_extra("ray")
    assert check.status == "warn" and "not installed" in check.detail and check.hint == "pip install -e '.[ray]'"
