"""benchmarks/parity/official_parity.py: our learner is the official RLPD learner (issue 24), checked against the user's
own clone of github.com/ikostrikov/rlpd when one is here (RLPD_OFFICIAL, or /work/official-rlpd) and its
tensorflow-probability JAX substrate imports; its argument errors are checked always."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ["-m", "benchmarks.parity.official_parity"]  # run from ROOT, the package's parent
DEFAULT_CLONE = Path("/work/official-rlpd")
# Float rounding of float32 params of magnitude ~0.3 is ~3e-8. A changed piece of the update moves most entries
# of some leaf by up to Adam's step (lr = 3e-4) and a changed decay mask every LayerNorm scale by lr · 0.01 =
# 3e-6 per critic step; what float rounding can do beyond 1e-6 (the script's OFF) is move a rare entry whose
# gradient is of the order of Adam's eps (docs/results/parity.md).
MAX_DIFF = 1e-4  # < lr / 3: no entry took a step of another sign
MAX_LEAF_FRACTION = 0.01  # of any one leaf's entries off by more than OFF


def official_clone() -> Path | None:
    path = Path(os.environ["RLPD_OFFICIAL"]) if os.environ.get("RLPD_OFFICIAL") else DEFAULT_CLONE
    return path if (path / "rlpd" / "agents" / "sac" / "sac_learner.py").is_file() else None


def official_skip_reason() -> str | None:
    if official_clone() is None:
        return ("no official checkout: set RLPD_OFFICIAL to a clone of github.com/ikostrikov/rlpd "
                f"(or clone it to {DEFAULT_CLONE})")
    try:
        if importlib.util.find_spec("tensorflow_probability") is None:
            raise ImportError("tensorflow_probability is not installed")
        import tensorflow_probability.substrates.jax  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - an old tfp raises AttributeError inside its jax backend
        return f"tensorflow_probability.substrates.jax does not import ({exc}): pip install --pre tfp-nightly"
    return None


def run_parity(only: str) -> dict:
    reason = official_skip_reason()
    if reason:
        pytest.skip(reason)
    proc = subprocess.run([sys.executable, *SCRIPT, "--official", str(official_clone()), "--tiny", "--updates", "2",
                           "--only", only, "--json"], cwd=ROOT, capture_output=True, text=True, timeout=580)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def parity() -> dict:
    return run_parity("state-wd,init,mask")


def assert_rounding(case: dict) -> None:
    assert [row["update"] for row in case["rows"]] == [1, 2]
    for row in case["rows"]:
        for group in ("critic", "target", "actor", "temperature"):
            where = (case["key"], row["update"], group, row[group])
            assert row[group]["moved"] > 0, where
            assert row[group]["diff"] <= MAX_DIFF and row[group]["worst_leaf_fraction"] <= MAX_LEAF_FRACTION, where


def test_update_matches_the_official_update_to_float_rounding(parity):
    """Same weights, batches and draws, two updates: E 4, Z 2, UTD 2, LayerNorm, entropy backup, weight decay
    0.01 (so the decay mask acts too)."""
    [case] = parity["cases"]
    assert case["key"] == "state-wd"
    assert_rounding(case)


@pytest.mark.slow
def test_pixel_update_matches_the_official_drq_update_with_the_trunk_shared_where_ours_shares_it():
    """The D4PG encoder learner against DrQLearner (E = Z: the official DrQ target on a subset does not run on
    flax 0.12), the official actor step moved after the critic steps as ours; the shift is ours on both."""
    result = run_parity("pixels-shared-after,init-pixels")
    [case] = result["cases"]
    assert_rounding(case)
    kernels = {r["kernel"] for r in result["init"]}
    assert {"critic/head/Dense_0/kernel", "actor/head/Dense_0/kernel", "critic/trunk/Conv_0/kernel"} <= kernels
    assert_xavier_uniform(result["init"])  # the latent Dense(50) included


def test_both_learners_draw_the_same_randomness(parity):
    d = parity["draws"]
    assert d["given_eps_is_ours"] and d["tfp_eps_is_transpose"] and not d["tfp_eps_is_ours"]
    assert d["official_shift_is_crop"] and d["our_shift_is_crop"]


def test_init_is_the_official_xavier_uniform(parity):
    """Every kernel, ours and the official's, has the xavier_uniform std (within sampling error) and fills the
    uniform box: he_normal (std 2.2x on the first layer here, truncated tails past the bound) fails both."""
    assert {r["agent"] for r in parity["init"]} == {"state"}
    assert len(parity["init"]) == 7  # critic: 2 hidden + head; actor: 2 hidden + mean + log_std
    assert_xavier_uniform(parity["init"])


def assert_xavier_uniform(rows: list[dict]) -> None:
    for r in rows:
        tol = 2.5 / np.sqrt(r["n"])  # ~5 standard errors of a uniform sample's std
        for side in ("ours", "official"):
            assert abs(r[f"{side}_std"] / r["xavier_std"] - 1) < tol, (side, r)
            assert 0.8 < r[f"{side}_max_over_bound"] <= 1.0 + 1e-6, (side, r)


def test_weight_decay_mask_is_the_official_decay_mask_fn(parity):
    rows = parity["decay"]
    assert any(r["leaf"].endswith("LayerNorm_0/scale") for r in rows)
    for r in rows:
        assert r["ours_decays"] == r["official_decays"] == r["official_decay_mask_fn"], r
        assert r["ours_decays"] == (not r["leaf"].endswith("bias")), r


# --- argument errors (always run) ---------------------------------------------------------------------------

def run_script(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *SCRIPT, *args], cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_official_that_is_not_an_rlpd_clone_is_one_clear_error(tmp_path):
    (tmp_path / "README.md").write_text("not rlpd")
    proc = run_script("--official", str(tmp_path))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert proc.stderr.startswith(f"error: --official {tmp_path}: not a clone of ikostrikov/rlpd")
    assert "hint:" in proc.stderr


def test_argument_errors_exit_2_without_traceback(tmp_path):
    for args, message in ((["--official", str(tmp_path / "missing")], "no such directory"),
                          (["--official", str(tmp_path), "--only", "nope"], "--only 'nope': no such section"),
                          (["--official", str(tmp_path), "--updates", "0"], "--updates 0: need at least 1")):
        proc = run_script(*args)
        assert proc.returncode == 2, (args, proc.stderr)
        assert message in proc.stderr and "Traceback" not in proc.stderr, (args, proc.stderr)
    proc = run_script()  # --official is required (argparse's own usage error)
    assert proc.returncode == 2 and "--official" in proc.stderr and "Traceback" not in proc.stderr


def test_the_speed_ab_times_both_updates_interleaved_once_neither_compiles():
    """benchmarks/speed/official_ab.py at a tiny size: both learners timed in the same rounds, after their
    warm-up calls stopped compiling (the official update compiles on its first few calls)."""
    reason = official_skip_reason()
    if reason:
        pytest.skip(reason)
    proc = subprocess.run([sys.executable, "-m", "benchmarks.speed.official_ab", "--official", str(official_clone()),
                           "--tiny", "--configs", "locomotion", "--rounds", "2", "--calls", "1", "--json"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (row,) = json.loads(proc.stdout.strip().splitlines()[-1])["configs"]
    assert row["config"] == "locomotion" and row["rounds"] == 2
    for name in ("ours", "official"):
        first = row[f"{name}_first_calls_s"]
        assert len(first) >= 2 and first[-1] < first[0] / 4, (name, first)  # the last warm-up call compiled nothing
        assert row[f"{name}_s_per_env_step"] > 0
    assert row["ours_over_official"] == pytest.approx(row["ours_s_per_env_step"] / row["official_s_per_env_step"],
                                                      rel=0.02)
    assert 0 < row["ceiling_over_official"] and row["ceiling_gflops_per_s"] > 0
