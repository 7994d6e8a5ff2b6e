"""Trackers, videos and the one-file report through the real CLI, on one tiny run shared by the module.

The run logs to W&B in offline mode and to TensorBoard and records a video; the files they write are read
back here with the trackers' own record formats (W&B's LevelDB-style log of protobuf records, TFRecord
event files) and compared with the run's CSVs.
"""

from __future__ import annotations

import io
import json
import os
import struct

import numpy as np
import pandas as pd
import pytest

from rlpd_cli.results import find_run_dirs
from tests.test_runner import rlpd, tiny_suite


def tracker_env(tmp, store) -> dict:
    return {"MINARI_DATASETS_PATH": str(store), "WANDB_MODE": "offline", "WANDB_CONFIG_DIR": str(tmp / "wb-config"),
            "WANDB_CACHE_DIR": str(tmp / "wb-cache"), "WANDB_DATA_DIR": str(tmp / "wb-data")}


@pytest.fixture(scope="module")
def tracked(tmp_path_factory, _embedded_store):
    tmp = tmp_path_factory.mktemp("tracked")
    out = tmp / "out"
    suite = tiny_suite(tmp, steps=300)  # eval at 0, 150, 300; train rows every 50 from 150
    result = rlpd("run", str(suite), "--out", str(out), "--log", "wandb,tensorboard", "--set", "budget.video_every=300",
                  env=tracker_env(tmp, _embedded_store), timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    (rd,) = find_run_dirs(out)
    return out, rd


# -- reading the trackers' files --------------------------------------------------------------------------
def wandb_records(path):
    """Records of a .wandb file: a 7-byte header, then LevelDB log blocks (32 KiB) of protobuf records."""
    from wandb.proto import wandb_internal_pb2 as pb

    data, pos, buf, out = path.read_bytes(), 7, b"", []
    assert data[:4] == b":W&B"
    while pos + 7 <= len(data):
        left = 32768 - pos % 32768
        if left < 7:
            pos += left
            continue
        _, length, kind = struct.unpack("<IHB", data[pos:pos + 7])
        buf += data[pos + 7:pos + 7 + length]
        pos += 7 + length
        if kind in (1, 4):  # FULL or LAST
            record = pb.Record()
            record.ParseFromString(buf)
            out.append(record)
            buf = b""
    return out


def tensorboard_scalars(logdir) -> dict[str, dict[int, float]]:
    """tag -> {step: value} from TFRecord event files (length, crc, event proto, crc)."""
    from tensorboardX.proto import event_pb2

    scalars: dict[str, dict[int, float]] = {}
    for path in sorted(logdir.glob("events.out.tfevents.*")):
        data, pos = path.read_bytes(), 0
        while pos < len(data):
            (length,) = struct.unpack("<Q", data[pos:pos + 8])
            event = event_pb2.Event()
            event.ParseFromString(data[pos + 12:pos + 12 + length])
            pos += 12 + length + 4
            for value in event.summary.value:
                scalars.setdefault(value.tag, {})[event.step] = value.simple_value
    return scalars


def test_wandb_offline_run_holds_config_and_metrics_at_their_steps(tracked):
    _, rd = tracked
    status = rd.read_status()
    (run_file,) = (rd.path / "wandb").glob("offline-run-*/run-*.wandb")
    records = wandb_records(run_file)
    (run,) = [r.run for r in records if r.WhichOneof("record_type") == "run"]
    assert run.run_id == status["wandb_id"] and run.run_id.startswith(status["run_id"])
    assert run.run_group == "tiny/pointmaze-umaze/rlpd" and run.display_name == "pointmaze-umaze/rlpd/seed_0"
    config = {item.key: json.loads(item.value_json) for item in run.config.update}
    assert config["run_id"] == status["run_id"] and config["agent"]["hidden_dim"] == 16
    history = [{(i.key or "/".join(i.nested_key)): json.loads(i.value_json) for i in r.history.item}
               for r in records if r.WhichOneof("record_type") == "history"]
    evals = pd.read_csv(rd.path / "eval.csv")
    logged = {h["env_step"]: h["eval/episode_length"] for h in history if "eval/episode_length" in h}
    assert logged == dict(zip(evals["step"], evals["episode_length"], strict=True))
    train = pd.read_csv(rd.path / "train.csv")
    losses = {h["env_step"]: h["train/critic_loss"] for h in history if "train/critic_loss" in h}
    assert sorted(losses) == list(train["step"])
    np.testing.assert_allclose([losses[s] for s in train["step"]], train["critic_loss"], rtol=1e-5)
    (video,) = [h for h in history if "eval/video/path" in h]
    assert video["env_step"] == 300
    assert list((run_file.parent / "files" / "media" / "videos").rglob("*.mp4"))


def test_tensorboard_event_files_hold_the_csv_metrics(tracked):
    _, rd = tracked
    scalars = tensorboard_scalars(rd.path / "tensorboard")
    evals = pd.read_csv(rd.path / "eval.csv")
    assert scalars["eval/normalized_score"] == pytest.approx(dict(zip(evals["step"], evals["normalized_score"],
                                                                       strict=True)))
    train = pd.read_csv(rd.path / "train.csv")
    assert sorted(scalars["train/q_max"]) == list(train["step"])
    np.testing.assert_allclose([scalars["train/q_max"][s] for s in train["step"]], train["q_max"], rtol=1e-5)


def test_video_decodes_with_one_frame_per_step_of_its_episode(tracked):
    from rlpd_cli.video import count_frames

    _, rd = tracked
    (entry,) = json.loads((rd.path / "videos" / "index.json").read_text())  # step 0 has no video
    assert entry["step"] == 300 and entry["file"] == "videos/step_300.mp4"
    path = rd.path / entry["file"]
    assert count_frames(path) == entry["frames"]
    # The reset frame plus one per step: 301 when the episode ran to the 300-step horizon (return 0:
    # PointMaze's sparse reward never paid, so it never terminated at the goal).
    if entry["episode_return"] == 0:
        assert entry["frames"] == 301
    assert 2 <= entry["frames"] <= 301
    import imageio.v2 as imageio

    with imageio.get_reader(path) as reader:
        first = reader.get_data(0)
    assert first.shape == (192, 192, 3) and first.std() > 1  # a rendered maze, not a blank frame
    status = rd.read_status()
    assert status["latest_video"] == "videos/step_300.mp4" and status["video_time_s"] > 0


def test_piped_status_and_report_show_full_names_and_json_round_trips(tracked):
    out, rd = tracked
    full = str(rd.path.relative_to(out))  # tiny/pointmaze-umaze/rlpd/seed_0-<run id>
    piped = rlpd("status", str(out))  # stdout is a pipe here, 80 columns by default
    assert piped.returncode == 0 and full in piped.stdout
    rows = json.loads(rlpd("status", str(out), "--format", "json").stdout)
    assert [r["run"] for r in rows] == [full] and rows[0]["state"] == "done" and rows[0]["step"] == 300
    csv_rows = pd.read_csv(io.StringIO(rlpd("status", str(out), "--format", "csv").stdout))
    assert list(csv_rows["run"]) == [full] and list(csv_rows["step"]) == [300]
    watched = rlpd("status", str(out), "--watch", "--interval", "0.2", timeout=60)  # nothing running: returns
    assert watched.returncode == 0 and full in watched.stdout

    report = rlpd("report", str(out), env={"COLUMNS": "40"})
    assert report.returncode == 0, report.stderr
    assert "pointmaze-umaze" in report.stdout and str(out / "report" / "index.html") in report.stdout
    as_json = rlpd("report", str(out), "--format", "json")
    summary = json.loads(as_json.stdout)
    saved = pd.read_csv(out / "report" / "summary.csv")
    assert [r["task"] for r in summary] == list(saved["task"]) and summary[0]["n"] == 1
    assert summary[0]["final_mean"] == pytest.approx(float(saved["final_mean"][0]))


def test_html_report_is_one_self_contained_page_with_the_last_video(tracked):
    out, rd = tracked
    page = (out / "report" / "index.html").read_text()
    assert "<table" in page and "pointmaze-umaze" in page
    assert page.count("src='data:image/png;base64,") >= 3  # curves, aggregates, profiles, Q-values inline
    assert "src='data:video/mp4;base64," in page
    link = f"../{rd.path.relative_to(out).as_posix()}/videos/step_300.mp4"
    assert link in page and link in (out / "report" / "summary.md").read_text()
    assert "src='http" not in page and "href='http" not in page  # nothing fetched from elsewhere


RENDER_CHECK = """
import json, sys
import numpy as np
from rlpd_cli.video import use_headless_gl
use_headless_gl()
from rlpd_cli.tasks.registry import get_task
out = {}
for name in sys.argv[1:]:
    env = get_task(name).make_env(0, eval=True, render_size=48)
    env.reset(seed=0)
    frames = [env.render()]
    for _ in range(2):
        env.step(np.zeros(env.action_space.shape, np.float32))
        frames.append(env.render())
    env.close()
    out[name] = [list(frames[0].shape), float(np.std(frames[-1]))]
print(json.dumps(out))
"""


def test_every_shipped_task_family_renders_headless(tmp_path):
    import subprocess
    import sys

    families = ["pointmaze-umaze", "antmaze-umaze", "pen-binary", "hopper-medium"]  # PointMaze, AntMaze, Adroit, MuJoCo
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    result = subprocess.run([sys.executable, "-c", RENDER_CHECK, *families], capture_output=True, text=True,
                            timeout=300, env={**env, "MINARI_DATASETS_PATH": str(tmp_path)}, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    shapes = json.loads(result.stdout.strip().splitlines()[-1])
    for name in families:
        shape, spread = shapes[name]
        assert shape == [48, 48, 3] and spread > 1, (name, shape, spread)
