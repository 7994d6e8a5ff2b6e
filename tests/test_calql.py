"""Cal-QL (issue 28, algo: calql): the conservative logsumexp and its importance weights, the Monte-Carlo returns,
the calibration bound, the batches that carry V_MC, the presets, one tiny run through `rlpd run`, and resume
in both phases."""

from __future__ import annotations

import json
import math

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from flax import serialization

from rlpd_cli import agents
from rlpd_cli.ablations import factor_variants
from rlpd_cli.agents import calql
from rlpd_cli.agents.config import AgentConfig, resolve_agent
from rlpd_cli.data import MixedSampler, OfflineData, ReplayBuffer
from rlpd_cli.data.returns import mc_returns
from rlpd_cli.results import RunDir
from rlpd_cli.specs import Budget, RunSpec, TaskEntry
from tests.train_util import run_one_run_suite, run_to_end

# --------------------------------------------------------------------------------------------------------
# The conservative term
# --------------------------------------------------------------------------------------------------------


def test_logsumexp_and_importance_weights_match_a_hand_computation():
    # one critic, n = 2 samples per proposal, one state, |A| = 2: the uniform density on [-1, 1]^2 is 1/4
    q_rand = jnp.array([[[1.0], [0.0]]])
    q_cur = jnp.array([[[2.0], [-1.0]]])
    q_next = jnp.array([[[0.5], [1.5]]])
    log_pi_cur, log_pi_next = jnp.array([[-1.0], [0.5]]), jnp.array([[0.3], [-0.2]])
    terms = [1 + 2 * math.log(2), 0 + 2 * math.log(2), 2 + 1, -1 - 0.5, 0.5 - 0.3, 1.5 + 0.2]
    expected = math.log(sum(math.exp(t) for t in terms))
    got = calql.cql_logsumexp(q_rand, q_cur, q_next, log_pi_cur, log_pi_next, act_dim=2)
    assert got.shape == (1, 1)
    np.testing.assert_allclose(float(got[0, 0]), expected, rtol=1e-6)
    # temperature τ: τ·log Σ exp(x / τ)
    got = calql.cql_logsumexp(q_rand, q_cur, q_next, log_pi_cur, log_pi_next, act_dim=2, temp=2.0)
    np.testing.assert_allclose(float(got[0, 0]), 2 * math.log(sum(math.exp(t / 2) for t in terms)), rtol=1e-6)
    # Cal-QL: the policy actions' Q values (not the uniform ones) are first raised to V_MC(s) = 1.0
    bounded = [1 + 2 * math.log(2), 0 + 2 * math.log(2), 2 + 1, 1 - 0.5, 1 - 0.3, 1.5 + 0.2]
    got = calql.cql_logsumexp(q_rand, q_cur, q_next, log_pi_cur, log_pi_next, act_dim=2,
                              mc_returns=jnp.array([1.0]))
    np.testing.assert_allclose(float(got[0, 0]), math.log(sum(math.exp(t) for t in bounded)), rtol=1e-6)


def test_the_calibration_bound_binds_where_q_is_below_the_monte_carlo_value():
    qs = jnp.array([[[-3.0, 2.0, 0.5]], [[1.0, 5.0, -9.0]]])  # [E=2, n=1, B=3]
    mc = jnp.array([-1.0, 3.0, -jnp.inf])  # the last row is online: no V_MC
    np.testing.assert_array_equal(calql.calibrate(qs, mc), [[[-1.0, 3.0, 0.5]], [[1.0, 5.0, -9.0]]])
    # binding: (-3 < -1), (2 < 3) on critic 0; neither on critic 1; the online row never counts -> 2 of 4
    assert float(calql.binding_fraction(qs, mc)) == 0.5
    assert float(calql.binding_fraction(qs, jnp.full(3, -jnp.inf))) == 0.0
    # with a bound below every Q, Cal-QL's term is CQL's
    args = (qs, qs + 1, qs - 1, jnp.zeros((1, 3)), jnp.zeros((1, 3)))
    np.testing.assert_array_equal(calql.cql_logsumexp(*args, act_dim=2, mc_returns=jnp.full(3, -100.0)),
                                  calql.cql_logsumexp(*args, act_dim=2))


# --------------------------------------------------------------------------------------------------------
# Monte-Carlo return-to-go
# --------------------------------------------------------------------------------------------------------


def test_monte_carlo_returns_on_a_hand_made_episode_set():
    g = 0.9
    # a terminal episode, an empty one, a truncated (time-limit) one, a one-step terminal one
    rewards = np.array([1.0, 2.0, 3.0, 1.0, 1.0, 4.0], np.float32)
    terminals = np.array([0, 0, 1, 0, 0, 1], bool)
    lengths = np.array([3, 0, 2, 1])
    got = mc_returns(rewards, terminals, lengths, g)
    expected = [1 + g * (2 + g * 3), 2 + g * 3, 3, 1 + g * 1, 1, 4]  # nothing bootstrapped past a truncation
    np.testing.assert_allclose(got, expected, rtol=1e-6)
    assert got.dtype == np.float32
    # a terminal inside an episode cuts the sum there
    np.testing.assert_allclose(mc_returns(np.array([1.0, 1.0, 1.0]), np.array([0, 1, 0]), [3], g),
                               [1 + g, 1, 1], rtol=1e-6)


def test_sparse_episodes_that_never_reach_the_goal_get_the_infinite_horizon_value():
    g = 0.99
    # step reward -1 until the goal (0, terminal); a failed episode (time-limit) and a successful one
    rewards = np.array([-1, -1, -1, -1, -1, 0], np.float32)
    terminals = np.array([0, 0, 0, 0, 0, 1], bool)
    got = mc_returns(rewards, terminals, [3, 3], g, sparse_neg=-1.0)
    np.testing.assert_allclose(got[:3], [-1 / (1 - g)] * 3, rtol=1e-6)  # -100 at every step
    np.testing.assert_allclose(got[3:], [-1 - g, -1, 0], rtol=1e-6)
    # the same data, dense (no sparse rule): the truncated episode's plain discounted sum
    np.testing.assert_allclose(mc_returns(rewards, terminals, [3, 3], g)[:3], [-1 - g - g * g, -1 - g, -1], rtol=1e-6)
    # Cal-QL's AntMaze reward 10 r - 5: a failure is all -5 -> -500
    np.testing.assert_allclose(mc_returns(np.full(4, -5.0), np.zeros(4, bool), [4], g, sparse_neg=-5.0),
                               [-500.0] * 4, rtol=1e-6)


def test_offline_rows_carry_their_returns_and_online_rows_none():
    obs = np.arange(7 * 2, dtype=np.float32).reshape(7, 2)  # 2 episodes of 3 and 2 transitions: 7 obs rows
    offline = OfflineData(obs, np.zeros((5, 1), np.float32), np.arange(5, dtype=np.float32), np.zeros(5, bool), [3, 2])
    online = ReplayBuffer(2, 1, 10)
    online.insert(np.zeros(2), np.zeros(1), 0.0, 1.0, np.zeros(2))
    mc = np.array([10, 11, 12, 13, 14], np.float32)
    batch = MixedSampler(online, offline, 8, 6, mc_returns=mc).sample(np.random.default_rng(0), utd=3)
    assert batch["mc_returns"].shape == (3, 8)
    assert np.isneginf(batch["mc_returns"][:, :2]).all()
    # an offline row's V_MC is the one of the transition it is: reward t has return 10 + t here
    np.testing.assert_array_equal(batch["mc_returns"][:, 2:], 10 + batch["rewards"][:, 2:])
    # without mc_returns the batch is the five keys every other learner reads
    assert "mc_returns" not in MixedSampler(online, offline, 8, 6).sample(np.random.default_rng(0))


# --------------------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------------------


def test_presets_give_the_official_values_and_leave_other_run_ids_alone():
    cfg = resolve_agent([{"hidden_dim": 64}], {"algo": "calql"})
    assert (cfg.pretrains, cfg.buffer, cfg.offline_ratio, cfg.utd, cfg.ensemble_size, cfg.critic_layer_norm) == \
        (True, "symmetric", 0.5, 1, 2, False)
    assert (cfg.cql_alpha, cfg.cql_n_actions, cfg.calql_bound, cfg.cql_max_target_backup, cfg.hidden_dim) == \
        (5.0, 10, True, True, 64)
    ant = resolve_agent([], {"algo": "calql", "preset": "antmaze"})
    assert (ant.cql_alpha, ant.cql_lagrange, ant.cql_target_action_gap, ant.num_layers, ant.critic_num_layers,
            ant.num_min_qs, ant.train_reward_scale, ant.train_reward_bias) == (5.0, True, 0.8, 2, 4, 2, 10.0, 5.0)
    adroit = resolve_agent([], {"algo": "calql", "preset": "adroit"})
    assert (adroit.cql_alpha, adroit.hidden_dim, adroit.critic_num_layers) == (1.0, 512, 3)
    assert resolve_agent([], {"algo": "calql", "calql_bound": False}).calql_bound is False  # plain CQL
    off = factor_variants(["calql_bound"])["calql_bound=off"][0]  # `rlpd ablate --factor calql_bound`
    assert resolve_agent([{"algo": "calql"}], off).calql_bound is False
    with pytest.raises(ValueError, match="symmetric"):
        resolve_agent([], {"algo": "calql", "buffer": "initialize"})
    # the new fields at their defaults leave every other config's run id as it was
    spec = RunSpec(suite="s", task=TaskEntry(name="pointmaze-umaze"), variant="rlpd", seed=0, agent=AgentConfig(),
                   budget=Budget())
    assert spec.run_id == RunSpec(**{**spec.model_dump(), "agent": AgentConfig(cql_alpha=5.0)}).run_id
    assert spec.run_id != RunSpec(**{**spec.model_dump(), "agent": AgentConfig(train_reward_scale=2.0)}).run_id


# --------------------------------------------------------------------------------------------------------
# Runs (real env, the embedded pointmaze-umaze data). One agent config for all, so one compiled update.
# --------------------------------------------------------------------------------------------------------

TINY = {"hidden_dim": 16, "batch_size": 16, "cql_n_actions": 4}
BUDGET = Budget(steps=30, eval_every=30, eval_episodes=1, log_every=10, checkpoint_every=10, pretrain_steps=40,
                pretrain_eval_every=40)


def test_a_tiny_suite_runs_through_rlpd_run(tmp_path, minari_store):
    rd, _ = run_one_run_suite(tmp_path, "calql", (
        "name: calql\nseeds: 1\n"
        "budget: {steps: 30, eval_every: 30, eval_episodes: 1, log_every: 10, checkpoint_every: 10, "
        "pretrain_steps: 40, pretrain_eval_every: 40}\n"
        "agent: {hidden_dim: 16, batch_size: 16, cql_n_actions: 4}\n"
        "tasks: [pointmaze-umaze]\nvariants:\n  calql: {algo: calql}\n"))
    ev, tr = pd.read_csv(rd.path / "eval.csv"), pd.read_csv(rd.path / "train.csv")
    assert list(ev["step"]) == [-40, 0, 30]
    assert list(tr["step"]) == [-30, -20, -10, 0, 10, 20, 30]  # pre-training at negative steps, then online
    for column in calql.TRAIN_METRICS:
        assert column in tr.columns, column
    assert tr[["critic_loss", "cql_penalty", "calibration_frac", "cql_alpha", "v_mc_mean"]].notna().all().all()
    assert tr["calibration_frac"].between(0, 1).all() and (tr["cql_alpha"] == 5.0).all()
    # PointMaze's step reward -1: V_MC lies in [-1 / (1 - γ), 0]
    assert tr["v_mc_mean"].between(-100, 0).all()
    pre, online = tr[tr["step"] <= 0], tr[tr["step"] > 0]
    assert pre["q_mean_online"].isna().all() and online["q_mean_online"].notna().all()  # 50/50 once online


def loop_spec() -> RunSpec:
    return RunSpec(suite="calql", task=TaskEntry(name="pointmaze-umaze"), variant="calql", seed=0,
                   agent=resolve_agent([TINY], {"algo": "calql"}), budget=BUDGET)


def read_logs(run_dir: RunDir) -> tuple[pd.DataFrame, pd.DataFrame]:
    return pd.read_csv(run_dir.path / "eval.csv"), pd.read_csv(run_dir.path / "train.csv")


def test_resume_in_either_phase(tmp_path, minari_store, monkeypatch):
    ref_ev, ref_tr = read_logs(run_to_end(loop_spec(), tmp_path / "ref"))
    # stopped in pre-training: no env state to lose, so that phase is the same run, bit for bit
    ev, tr = read_logs(run_to_end(loop_spec(), tmp_path / "pre", stop_at=-20, monkeypatch=monkeypatch))
    assert list(ev["step"]) == list(ref_ev["step"]) == [-40, 0, 30]
    pre = tr["step"] <= 0
    assert list(tr["step"]) == list(ref_tr["step"])
    for column in ("critic_loss", "cql_penalty", "calibration_frac", "actor_loss"):
        np.testing.assert_array_equal(tr.loc[pre, column], ref_tr.loc[ref_tr["step"] <= 0, column])
    np.testing.assert_array_equal(ev.loc[ev["step"] <= 0, "normalized_score"],
                                  ref_ev.loc[ref_ev["step"] <= 0, "normalized_score"])
    # stopped online: the step count goes on from the checkpoint, nothing logged twice
    run_dir = run_to_end(loop_spec(), tmp_path / "online", stop_at=20, monkeypatch=monkeypatch)
    ev, tr = read_logs(run_dir)
    assert list(ev["step"]) == [-40, 0, 30] and list(tr["step"]) == list(ref_tr["step"])
    assert run_dir.read_status()["step"] == 30 and not run_dir.checkpoint_dir.exists()


def test_a_checkpoint_saved_before_the_calql_fields_existed_still_resumes(tmp_path):
    # an unfinished RLPD run checkpointed by the previous version: its config JSON lacks the new fields
    config = AgentConfig(hidden_dim=8, ensemble_size=2, utd=1, batch_size=8)
    path = tmp_path / "agent.msgpack"
    saved_agent = agents.create_agent(config, 3, 2, seed=0)
    agents.save_agent(saved_agent, path)
    payload = serialization.msgpack_restore(path.read_bytes())
    saved = json.loads(payload["config"])
    for field in ("cql_alpha", "cql_n_actions", "calql_bound", "cql_max_target_backup", "cql_temp", "cql_lagrange",
                  "cql_target_action_gap", "critic_num_layers", "train_reward_scale", "train_reward_bias"):
        del saved[field]
    payload["config"] = json.dumps(saved)
    path.write_bytes(serialization.msgpack_serialize(payload))
    template = agents.create_agent(config, 3, 2, seed=1)
    np.testing.assert_array_equal(agents.load_agent(template, path).rng, saved_agent.rng)  # seed 0's, not 1's
    with pytest.raises(agents.CheckpointError, match="different agent config"):  # a real change still refuses
        agents.load_agent(template.replace(config=config.model_copy(update={"hidden_dim": 4})), path)
