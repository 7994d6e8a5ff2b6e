"""Off2On (algo: off2on): the preset, the density-ratio loss and the priorities by hand, the ensemble's action
and its Q rule, the balanced sampler's statistics and its state, resume in every phase, and one tiny run
through `rlpd run` and `rlpd report`."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from rlpd_cli import agents
from rlpd_cli.agents import calql, off2on
from rlpd_cli.agents.config import AgentConfig, resolve_agent
from rlpd_cli.agents.networks import sample_tanh_normal
from rlpd_cli.cli import app
from rlpd_cli.data.balanced import BalancedSampler, SumTree
from rlpd_cli.data.buffer import ReplayBuffer
from rlpd_cli.data.offline import OfflineData
from rlpd_cli.specs import Budget, RunSpec, TaskEntry, hashed_fields
from tests.train_util import run_one_run_suite, run_to_end

TINY = {"hidden_dim": 16, "batch_size": 8, "cql_n_actions": 3, "num_agents": 3, "ratio_batch_size": 4,
        "cql_bc_steps": 2}


def tiny(**fields) -> AgentConfig:
    return resolve_agent([], {"algo": "off2on", **TINY, **fields})  # the preset's widths are the official 256


def test_the_preset_is_the_official_recipe_and_other_run_ids_stay():
    cfg = resolve_agent([], {"algo": "off2on"})
    assert (cfg.buffer, cfg.num_agents, cfg.ensemble_size, cfg.num_min_qs, cfg.utd) == ("balanced", 5, 2, 2, 1)
    assert (cfg.cql_alpha, cfg.actor_lr, cfg.finetune_actor_lr, cfg.critic_lr) == (5.0, 1e-4, 3e-4, 3e-4)
    assert (cfg.ratio_temperature, cfg.ratio_lr, cfg.ratio_batch_size, cfg.init_online_fraction) == (5.0, 3e-4, 256, 0.5)
    assert cfg.pretrains and cfg.uses_offline_data and cfg.default_target_entropy(6) == -6.0
    # the new fields are out of every other config's run id at their defaults
    dumped = hashed_fields("agent", AgentConfig().model_dump())
    assert not {"num_agents", "ratio_temperature", "init_online_fraction", "cql_bc_steps"} & set(dumped)
    with pytest.raises(ValueError, match="balanced"):
        resolve_agent([], {"algo": "off2on", "buffer": "symmetric"})


def test_the_density_ratio_loss_and_the_priorities_by_hand():
    w_off, w_on = jnp.array([1.0, 3.0]), jnp.array([1.0, 0.5])
    # mean_off −log(2/(w+1)) = (0 + log 2)/2;  mean_on log(2w/(w+1)) = (0 + log(2/3))/2
    expected = math.log(2) / 2 - math.log(2 / 3) / 2
    assert float(off2on.ratio_loss(w_off, w_on)) == pytest.approx(expected, rel=1e-6)
    # T = 2: w^(1/2) over mean_off w^(1/2) = (1 + 3)/2 = 2, clipped to [1e-3, 1e3]
    prio = off2on.new_priorities(jnp.array([4.0, 0.0, 1e8]), jnp.array([1.0, 9.0]), 2.0)
    np.testing.assert_allclose(np.asarray(prio), [1.0, 1e-3, 1e3], rtol=1e-6)


def test_the_ratio_net_starts_at_one_and_learns_online_rows_are_likelier():
    cfg = tiny()
    module, tx = off2on.ratio_net(cfg)
    on, off = jnp.ones((64, 2)), -jnp.ones((64, 2))
    state = agents.create_agent(cfg, 2, 1, 0).ratio
    params, opt = state.params, state.opt_state
    zero = jnp.zeros((64, 1))
    assert float(module.apply({"params": params}, on[:1], zero[:1])[0]) == pytest.approx(1.0, abs=0.5)

    @jax.jit
    def step(params, opt):
        grads = jax.grad(lambda p: off2on.ratio_loss(module.apply({"params": p}, off, zero),
                                                     module.apply({"params": p}, on, zero)))(params)
        updates, opt = tx.update(grads, opt, params)
        return jax.tree.map(lambda a, b: a + b, params, updates), opt

    for _ in range(300):
        params, opt = step(params, opt)
    w_on, w_off = module.apply({"params": params}, on[:1], zero[:1]), module.apply({"params": params}, off[:1], zero[:1])
    assert float(w_on[0]) > 1.2 and float(w_off[0]) < 0.8  # d_on / d_off moves up online, down offline


def test_the_ensemble_acts_by_the_moment_matched_mixture():
    means = jnp.array([[0.0], [2.0]])
    log_stds = jnp.log(jnp.array([[1.0], [1.0]]))
    mean, log_std = off2on.ensemble_moments(means, log_stds)
    # μ̄ = 1, σ̄² = mean(μ² + σ²) − μ̄² = (1 + 5)/2 − 1 = 2
    assert float(mean[0]) == 1.0 and float(jnp.exp(2 * log_std[0])) == pytest.approx(2.0, rel=1e-6)
    cfg = tiny()
    agent = agents.create_agent(cfg, 4, 2, 0, pretraining=True)
    obs = np.linspace(-1, 1, 8, dtype=np.float32).reshape(2, 4)
    actor = calql.networks(off2on.member_config(cfg), 2).actor
    member = [actor.apply({"params": jax.tree.map(lambda x, i=i: x[i], agent.actor.params)}, obs) for i in range(3)]
    mu = np.mean([m[0] for m in member], axis=0)
    np.testing.assert_allclose(agents.eval_actions(agent, obs), np.tanh(mu), rtol=1e-5, atol=1e-6)


def test_the_actor_takes_the_mean_over_agents_of_each_twin_minimum():
    cfg = tiny(backup_entropy=True)
    agent = agents.create_agent(cfg, 4, 2, 1)  # the fine-tuning agent
    rng = np.random.default_rng(0)
    b = {"observations": rng.normal(size=(8, 4)), "actions": rng.uniform(-1, 1, (8, 2)),
         "rewards": rng.normal(size=8), "masks": np.ones(8), "next_observations": rng.normal(size=(8, 4)),
         "online_rows": np.zeros(8), **{k: rng.normal(size=(4, 4 if "obs" in k else 2)) for k in off2on.RATIO_KEYS}}
    b = {k: jnp.asarray(v, jnp.float32) for k, v in b.items()}
    key = jax.random.PRNGKey(3)
    nets = {k: getattr(agent, k) for k in ("actor", "critic", "target_critic", "temperature", "ratio")}
    _, _, info = jax.jit(off2on.finetune_step, static_argnums=(0, 1))(cfg, 2, nets, b, key)
    # by hand, member by member: Q(s, ã) = (1/N) Σ_i min(Q_i1, Q_i2); y_i with each member's own target
    critic = calql.networks(off2on.member_config(cfg), 2).critic
    policy = off2on.ensemble_policy(cfg, 2)
    k_next, k_pi = jax.random.split(key)
    a_pi, log_pi = sample_tanh_normal(k_pi, *policy.apply({"params": agent.actor.params}, b["observations"]))
    a_next, log_next = sample_tanh_normal(k_next, *policy.apply({"params": agent.actor.params}, b["next_observations"]))

    def member(tree, i):
        return {"params": jax.tree.map(lambda x: x[i], tree)}

    q = np.mean([critic.apply(member(agent.critic.params, i), b["observations"], a_pi).min(0) for i in range(3)], 0)
    alpha = 1.0  # init_temperature
    assert float(info["actor_loss"]) == pytest.approx(float(np.mean(alpha * log_pi - q)), rel=1e-5)
    ys = [b["rewards"] + 0.99 * (critic.apply(member(agent.target_critic.params, i), b["next_observations"],
                                              a_next).min(0) - alpha * log_next) for i in range(3)]
    assert float(info["target_q_mean"]) == pytest.approx(float(np.mean(ys)), rel=1e-5)


def test_each_member_pretrains_as_its_own_cql_agent_on_its_own_rows():
    """The N members are independent CQL agents: the stacked step gives member i exactly what one CQL critic
    step and one CQL actor step give it alone on its rows and its key (how the members are iterated, a
    sequential map for cache locality, must not mix them)."""
    cfg = tiny(num_agents=3)
    agent = agents.create_agent(cfg, 4, 2, 5, pretraining=True)
    rng = np.random.default_rng(1)
    b = {"observations": rng.normal(size=(3, 8, 4)), "actions": rng.uniform(-1, 1, (3, 8, 2)),
         "rewards": rng.normal(size=(3, 8)), "masks": np.ones((3, 8)), "next_observations": rng.normal(size=(3, 8, 4))}
    b = {k: jnp.asarray(v, jnp.float32) for k, v in b.items()}
    b["mc_returns"] = jnp.full((3, 8), -jnp.inf)
    members = {k: getattr(agent, k) for k in off2on._MEMBER_FIELDS}
    key, step = jax.random.PRNGKey(7), jnp.asarray(0)  # step 0 < cql_bc_steps: the actor's BC loss
    stacked, _ = jax.jit(off2on.pretrain_step, static_argnums=(0, 1))(cfg, 2, members, b, key, step)
    mcfg = off2on.member_config(cfg)
    nets = calql.networks(mcfg, 2)

    @jax.jit
    def alone(m, row, k):
        k_critic, k_actor = jax.random.split(k)
        alpha = jnp.exp(m["temperature"].params["log_temperature"])
        critic, target, _, _ = calql.critic_step(nets, mcfg, m["critic"], m["target_critic"], m["cql_multiplier"],
                                                 m["actor"].params, alpha, row, k_critic)
        actor, temperature, _ = off2on.cql_actor_step(nets, mcfg, m["actor"], m["temperature"], m["critic"].params,
                                                      row, k_actor, jnp.asarray(True))
        return {"critic": critic.params, "target_critic": target.params, "actor": actor.params,
                "temperature": temperature.params}

    for i, k in enumerate(jax.random.split(key, 3)):
        one = alone(jax.tree.map(lambda x, i=i: x[i], members), {name: v[i] for name, v in b.items()}, k)
        for name, params in one.items():
            ours = jax.tree.map(lambda x, i=i: x[i], stacked[name].params)
            for a, b_ in zip(jax.tree.leaves(ours), jax.tree.leaves(params), strict=True):
                np.testing.assert_allclose(np.asarray(a), np.asarray(b_), rtol=1e-5, atol=1e-6, err_msg=name)
        assert not np.allclose(np.asarray(jax.tree.leaves(stacked["critic"].params)[0][i]),
                               np.asarray(jax.tree.leaves(members["critic"].params)[0][i]))  # it did step


def offline_data(n: int, obs_dim: int = 3) -> OfflineData:
    obs = np.arange((n + 1) * obs_dim, dtype=np.float32).reshape(n + 1, obs_dim)
    return OfflineData(obs, np.zeros((n, 1), np.float32), np.zeros(n, np.float32), np.zeros(n, bool),
                       np.array([n]))


def filled_buffer(n: int, capacity: int, obs_dim: int = 3) -> ReplayBuffer:
    buf = ReplayBuffer(obs_dim, 1, capacity)
    for i in range(n):
        buf.insert(np.full(obs_dim, -1.0 - i), np.zeros(1), 0.0, 1.0, np.zeros(obs_dim))
    return buf


def test_the_sum_tree_finds_leaves_in_proportion_to_their_priority():
    tree = SumTree(5)
    tree.set(np.arange(5), [1.0, 0.0, 3.0, 2.0, 4.0])
    assert tree.total() == 10.0
    np.testing.assert_array_equal(tree.find(np.array([0.5, 1.0, 1.01, 3.9, 4.0, 5.9, 6.1, 9.99])),
                                  [0, 0, 2, 2, 2, 3, 4, 4])
    tree.set(np.array([4, 4]), [0.0, 1.0])  # a repeated leaf takes its last value
    assert tree.total() == 7.0


def test_balanced_replay_starts_at_init_online_fraction_and_follows_the_priorities():
    offline = offline_data(2_000)
    online = filled_buffer(1_000, 2_000)
    sampler = BalancedSampler(online, offline, 256, 8, init_online_fraction=0.75)
    # online rows enter at M f / ((1 - f) 1000) = 2000 * 0.75 / 250 = 6: 6000 of 8000 mass
    assert sampler.max_priority == 6.0
    rng = np.random.default_rng(0)
    batch = sampler.sample(rng, utd=40)
    assert batch["online_rows"].mean() == pytest.approx(0.75, abs=0.01)
    online_obs = batch["observations"][batch["online_rows"] == 1.0]
    assert (online_obs[:, 0] <= -1.0).all()  # online rows come from the online buffer, offline ones from offline
    assert (batch["observations"][batch["online_rows"] == 0.0][:, 0] >= 0.0).all()
    assert batch["ratio_online_observations"].shape == (40, 8, 3)
    # the sampled rows take their new priorities: every online row of that sample drops to 1e-3
    sampler.update_priorities(np.where(batch["online_rows"] == 1.0, 1e-3, 1.0))
    assert not sampler.pending and sampler.max_priority == 6.0
    frac = sampler.sample(rng, utd=40)["online_rows"].mean()
    untouched = 1_000 - len(np.unique(sampler_leaves_online(online_obs)))
    expected = untouched * 6.0 / (untouched * 6.0 + 2_000 + (1_000 - untouched) * 1e-3)
    assert frac == pytest.approx(expected, abs=0.02)


def sampler_leaves_online(online_obs: np.ndarray) -> np.ndarray:
    return (-online_obs[:, 0] - 1.0).astype(int)  # filled_buffer's row i has obs −1 − i


def test_a_restored_sampler_draws_the_rows_an_unbroken_one_does():
    offline, online = offline_data(500), filled_buffer(50, 100)
    a = BalancedSampler(online, offline, 32, 4, 0.5)
    rng = np.random.default_rng(1)
    for _ in range(5):
        a.sample(rng, 1)
        a.update_priorities(rng.uniform(0.01, 20.0, size=(1, 32)))
    b = BalancedSampler(online, offline, 32, 4, 0.5)
    b.load_state_dict(a.state_dict())
    np.testing.assert_array_equal(b.priorities(), a.priorities())
    assert b.max_priority == a.max_priority > 10.0  # grown past the initial 500 * 0.5 / 500 = 0.5
    fresh = BalancedSampler(online, offline, 32, 4, 0.5)
    ra, rb = np.random.default_rng(2), np.random.default_rng(2)
    np.testing.assert_array_equal(a.draw(ra, 3), b.draw(rb, 3))
    assert not np.array_equal(a.draw(ra, 3), fresh.draw(np.random.default_rng(2), 3))


BUDGET = Budget(steps=30, eval_every=30, eval_episodes=1, log_every=10, checkpoint_every=10, pretrain_steps=20,
                pretrain_eval_every=20)


def loop_spec() -> RunSpec:
    return RunSpec(suite="off2on", task=TaskEntry(name="pointmaze-umaze"), variant="off2on", seed=0,
                   agent=tiny(ratio_temperature=1.0), budget=BUDGET)


def read_logs(run_dir):
    drop = ["steps_per_s", "wall_time_s", "peak_rss_mb"]
    return (pd.read_csv(run_dir.path / "eval.csv").drop(columns=["wall_time_s", "env_steps_per_s"]),
            pd.read_csv(run_dir.path / "train.csv").drop(columns=drop))


def test_resume_in_every_phase_continues_the_same_rows_and_priorities(tmp_path, minari_store, monkeypatch):
    draws: list[np.ndarray] = []
    real_draw = BalancedSampler.draw

    def draw(self, rng, utd):
        leaves = real_draw(self, rng, utd)
        draws.append(leaves.copy())
        return leaves

    monkeypatch.setattr(BalancedSampler, "draw", draw)
    spec = loop_spec()
    ref_ev, ref_tr = read_logs(run_to_end(spec, tmp_path / "ref"))
    ref_draws, draws[:] = list(draws), []
    assert len(ref_draws) == 30 and ref_tr["online_frac"].notna().sum() == 3
    assert list(ref_tr["step"]) == [-10, 0, 10, 20, 30]
    # stopped in pre-training: the same run, bit for bit (the same offline rows, agent and priorities)
    ev, tr = read_logs(run_to_end(spec, tmp_path / "pre", stop_at=-10, monkeypatch=monkeypatch))
    pd.testing.assert_frame_equal(tr, ref_tr)
    pd.testing.assert_frame_equal(ev, ref_ev)
    np.testing.assert_array_equal(np.stack(draws), np.stack(ref_draws))
    draws[:] = []
    # stopped in fine-tuning at step 20: the checkpoint carries the priorities, so the first draw after the
    # resume is the unbroken run's (the env restarts its episode, so later rows' contents differ)
    run_dir = run_to_end(spec, tmp_path / "online", stop_at=20, monkeypatch=monkeypatch)
    assert len(draws) == 30
    np.testing.assert_array_equal(np.stack(draws[:21]), np.stack(ref_draws[:21]))
    ev, tr = read_logs(run_dir)
    assert list(tr["step"]) == list(ref_tr["step"]) and list(ev["step"]) == [-20, 0, 30]
    assert run_dir.read_status()["step"] == 30 and not run_dir.checkpoint_dir.exists()


def test_a_tiny_locomotion_suite_runs_through_rlpd_run_and_report(tmp_path, store):
    # halfcheetah-medium-replay-gen: made on first use from the shipped behaviour stream (no rollout)
    rd, out = run_one_run_suite(tmp_path, "off2on", (
        "name: off2on\nseeds: 1\n"
        "budget: {steps: 20, eval_every: 20, eval_episodes: 1, log_every: 10, checkpoint_every: 10, "
        "pretrain_steps: 10, pretrain_eval_every: 10}\n"
        "agent: {preset: locomotion, batch_size: 8, cql_n_actions: 3}\n"
        "tasks: [halfcheetah-medium-replay-gen]\nvariants:\n"
        "  off2on: {algo: off2on, num_agents: 2, ratio_batch_size: 4, hidden_dim: 16}\n"))
    ev, tr = pd.read_csv(rd.path / "eval.csv"), pd.read_csv(rd.path / "train.csv")
    assert list(ev["step"]) == [-10, 0, 20] and ev["normalized_score"].notna().all()
    assert tr.loc[tr["step"] < 0, "cql_penalty"].notna().all() and tr.loc[tr["step"] > 0, "ratio_loss"].notna().all()
    assert tr.loc[tr["step"] > 0, ["online_frac", "priority_mean"]].notna().all().all()
    result = CliRunner().invoke(app, ["report", str(out), "--out", str(tmp_path / "report")])
    assert result.exit_code == 0, result.output
