"""WSRL (issue 28, algo: wsrl): the preset and the pre-training config, Cal-QL's random-subset target (WSRL's
pre-training), the warm start from Cal-QL and from IQL, the warm-up (frozen policy, no update, the buffer holds
the policy's actions), one tiny run through `rlpd run` with no offline row in a fine-tuning batch, and resume
in every phase."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from rlpd_cli import agents, train
from rlpd_cli.agents import calql, iql, sac, wsrl
from rlpd_cli.agents.config import AgentConfig, resolve_agent
from rlpd_cli.cli import app
from rlpd_cli.results import RunDir
from rlpd_cli.specs import Budget, RunSpec, TaskEntry
from tests.train_util import run_one_run_suite, run_to_end


def test_the_preset_is_wsrl_and_pretrains_on_its_own_critic():
    cfg = resolve_agent([{"hidden_dim": 64, "batch_size": 96, "utd": 10}], {"algo": "wsrl"})
    assert (cfg.pretrains, cfg.offline_ratio, cfg.ensemble_size, cfg.num_min_qs, cfg.critic_layer_norm, cfg.utd,
            cfg.backup_entropy, cfg.actor_lr, cfg.temp_lr, cfg.batch_size, cfg.hidden_dim) == \
        (True, 0.0, 10, 2, True, 4, False, 1e-4, 1e-4, 96, 64)  # the batch and widths are the suite's
    assert cfg.uses_offline_data and cfg.uses_mc_returns and cfg.default_target_entropy(2) == -2.0
    pre = agents.pretraining_config(cfg)
    assert (pre.algo, pre.utd, pre.ensemble_size, pre.num_min_qs, pre.critic_layer_norm, pre.calql_bound,
            pre.cql_max_target_backup, pre.hidden_dim) == ("calql", 1, 10, 2, True, True, True, 64)
    by_iql = agents.pretraining_config(cfg.model_copy(update={"wsrl_pretrain": "iql"}))
    assert (by_iql.algo, by_iql.num_min_qs, by_iql.ensemble_size, by_iql.critic_layer_norm) == \
        ("iql_finetune", 10, 10, True)
    assert not cfg.model_copy(update={"wsrl_pretrain": "iql"}).uses_mc_returns
    assert agents.pretraining_config(resolve_agent([], {"algo": "calql"})).algo == "calql"  # the others: their own
    ant = resolve_agent([], {"algo": "wsrl", "preset": "antmaze"})
    assert (ant.critic_num_layers, ant.num_layers, ant.num_min_qs, ant.train_reward_scale, ant.cql_lagrange) == \
        (4, 2, 2, 10.0, True)
    # locomotion: the official WSRL pre-trains with CQL there (no bound); Cal-QL itself keeps its bound
    loco = [{"preset": "locomotion"}]
    assert not resolve_agent(loco, {"algo": "wsrl"}).calql_bound
    assert not agents.pretraining_config(resolve_agent(loco, {"algo": "wsrl"})).calql_bound
    assert resolve_agent(loco, {"algo": "calql"}).calql_bound
    assert resolve_agent(loco, {"algo": "wsrl", "calql_bound": True}).calql_bound  # the variant wins
    assert resolve_agent([{"preset": "antmaze"}], {"algo": "wsrl"}).calql_bound
    assert resolve_agent([], {"algo": "wsrl", "offline_ratio": 0.5}).offline_batch_size == 128  # with retention
    with pytest.raises(ValueError, match="symmetric"):
        resolve_agent([], {"algo": "wsrl", "buffer": "initialize"})


def test_new_fields_leave_other_run_ids_alone_and_warmup_is_wsrl_only():
    spec = RunSpec(suite="s", task=TaskEntry(name="pointmaze-umaze"), variant="rlpd", seed=0, agent=AgentConfig(),
                   budget=Budget())
    assert spec.run_id == RunSpec(**{**spec.model_dump(), "agent": AgentConfig(wsrl_pretrain="calql")}).run_id
    assert spec.run_id != RunSpec(**{**spec.model_dump(), "budget": Budget(warmup_steps=100)}).run_id
    assert train.online_warmup(spec) == (5_000, False)  # RLPD: budget.start_training, uniform
    w = RunSpec(**{**spec.model_dump(), "agent": resolve_agent([{"batch_size": 64}], {"algo": "wsrl"})})
    assert train.online_warmup(w) == (5_000, True)  # the official 5,000 steps of the policy
    w = RunSpec(**{**w.model_dump(), "budget": Budget(warmup_steps=10)})
    assert train.online_warmup(w) == (64, True)  # never before a batch of online rows


def test_calql_with_a_critic_subset_takes_the_min_of_a_random_z():
    cfg = resolve_agent([{"hidden_dim": 8, "batch_size": 5, "cql_n_actions": 2}],
                        {"algo": "calql", "cql_max_target_backup": False, "ensemble_size": 4, "num_min_qs": 2})
    agent = calql.create_agent(cfg, 3, 2, seed=0)
    nets = calql.networks(cfg, 2)
    rng = np.random.default_rng(0)
    batch = {"observations": rng.normal(size=(5, 3)), "actions": rng.uniform(-1, 1, (5, 2)),
             "rewards": rng.normal(size=5), "masks": np.ones(5), "next_observations": rng.normal(size=(5, 3)),
             "mc_returns": np.full(5, -np.inf)}
    batch = {k: jnp.asarray(v, jnp.float32) for k, v in batch.items()}
    # perturb the target critics so that each member's value differs
    target = agent.target_critic.replace(params=jax.tree.map(
        lambda p: p + 0.3 * jax.random.normal(jax.random.PRNGKey(1), p.shape), agent.target_critic.params))
    key = jax.random.PRNGKey(7)
    critic_step = jax.jit(calql.critic_step, static_argnums=(0, 1))  # as the update runs it: one program, not op by op
    *_, info = critic_step(nets, cfg, agent.critic, target, agent.cql_multiplier, agent.actor.params,
                           jnp.float32(0.1), batch, key)
    # by hand: the same keys, the subset from the target key, min over those Z target critics
    k_target, *_ = jax.random.split(key, 4)
    k_target, k_subset = jax.random.split(k_target)
    members = sac.sample_critic_subset(k_subset, 4, 2)
    mean, log_std = nets.actor.apply({"params": agent.actor.params}, batch["next_observations"])
    next_a, _ = calql.sample_tanh_normal(k_target, mean, log_std)
    all_q = nets.critic.apply({"params": target.params}, batch["next_observations"], next_a)  # [E, B]
    y = batch["rewards"] + cfg.discount * all_q[np.asarray(members)].min(axis=0)
    np.testing.assert_allclose(float(info["target_q_mean"]), float(y.mean()), rtol=1e-5)
    assert len(set(np.asarray(members).tolist())) == 2  # Z distinct members of the E
    # and not the min over all E (what calql.py takes when num_min_qs == ensemble_size): on this draw they differ
    everything = batch["rewards"] + cfg.discount * all_q.min(axis=0)
    assert float(info["target_q_mean"]) >= float(everything.mean())
    full = cfg.model_copy(update={"num_min_qs": 4})
    *_, info_all = critic_step(calql.networks(full, 2), full, agent.critic, target, agent.cql_multiplier,
                               agent.actor.params, jnp.float32(0.1), batch, key)
    k_all = jax.random.split(key, 4)[0]  # Z = E: the target key is not split (Cal-QL runs keep their draws)
    next_all, _ = calql.sample_tanh_normal(k_all, mean, log_std)
    y_all = batch["rewards"] + cfg.discount * nets.critic.apply({"params": target.params}, batch["next_observations"],
                                                                next_all).min(axis=0)
    np.testing.assert_allclose(float(info_all["target_q_mean"]), float(y_all.mean()), rtol=1e-5)


SMALL = {"hidden_dim": 8, "batch_size": 4, "cql_n_actions": 2}  # the preset's E 10, Z 2 (the algo preset wins)


def test_warm_start_from_calql_takes_over_the_whole_agent():
    cfg = resolve_agent([SMALL], {"algo": "wsrl"})
    pre = agents.create_agent(cfg, 3, 2, seed=0, pretraining=True)
    assert isinstance(pre, calql.CalQLAgent) and pre.config.algo == "calql"
    copy = jax.tree.map(np.asarray, (pre.actor, pre.critic, pre.target_critic, pre.temperature))
    obs = np.random.default_rng(0).normal(size=(6, 3)).astype(np.float32)
    before = calql.eval_actions(pre, obs)
    fine = agents.end_pretraining(pre, cfg)
    assert isinstance(fine, sac.Agent) and fine.config == cfg and agents.family(cfg) is wsrl
    for got, want in zip((fine.actor, fine.critic, fine.target_critic, fine.temperature), copy, strict=True):
        jax.tree.map(np.testing.assert_array_equal, jax.tree.map(np.asarray, got), want)  # optimiser states too
    np.testing.assert_array_equal(agents.eval_actions(fine, obs), before)
    fine, _ = agents.update(fine, {k: np.zeros((cfg.utd, 4, d), np.float32) if d else np.zeros((cfg.utd, 4), np.float32)
                                   for k, d in (("observations", 3), ("actions", 2), ("rewards", 0), ("masks", 0),
                                                ("next_observations", 3))})
    assert int(fine.critic_step) == cfg.utd  # RLPD's update, U critic steps, on the taken-over state


def test_warm_start_from_iql_keeps_its_deterministic_action():
    cfg = resolve_agent([SMALL], {"algo": "wsrl", "wsrl_pretrain": "iql", "init_temperature": 0.3})
    pre = agents.create_agent(cfg, 3, 2, seed=0, pretraining=True)
    assert isinstance(pre, iql.IQLAgent)
    # a trained-looking IQL policy: a non-zero log σ
    params = dict(pre.actor.params, log_std=jnp.asarray([-1.0, 0.5], jnp.float32))
    pre = pre.replace(actor=pre.actor.replace(params=params))
    obs = np.random.default_rng(1).normal(size=(6, 3)).astype(np.float32)
    before = iql.eval_actions(pre, obs)
    critic = jax.tree.map(np.asarray, pre.critic.params)
    fine = agents.end_pretraining(pre, cfg)
    np.testing.assert_allclose(agents.eval_actions(fine, obs), before, rtol=1e-6, atol=1e-7)
    mean, log_std = sac.networks(cfg, 2).actor.apply({"params": fine.actor.params}, obs)
    np.testing.assert_allclose(np.asarray(log_std), np.broadcast_to([-1.0, 0.5], (6, 2)), rtol=1e-6)
    jax.tree.map(np.testing.assert_array_equal, jax.tree.map(np.asarray, fine.critic.params), critic)
    assert float(jnp.exp(fine.temperature.params["log_temperature"])) == pytest.approx(0.3)


# --------------------------------------------------------------------------------------------------------
# Runs (real env, the embedded pointmaze-umaze data)
# --------------------------------------------------------------------------------------------------------

TINY = {"hidden_dim": 16, "batch_size": 16, "cql_n_actions": 4}
BUDGET = Budget(steps=30, eval_every=30, eval_episodes=1, log_every=10, checkpoint_every=10, pretrain_steps=20,
                pretrain_eval_every=20, warmup_steps=18)


def loop_spec(**agent) -> RunSpec:
    return RunSpec(suite="wsrl", task=TaskEntry(name="pointmaze-umaze"), variant="wsrl", seed=0,
                   agent=resolve_agent([TINY], {"algo": "wsrl", "ensemble_size": 4, **agent}), budget=BUDGET)


def test_the_warmup_acts_with_the_frozen_policy_and_the_batches_hold_no_offline_row(tmp_path, minari_store,
                                                                                       monkeypatch):
    events: list[tuple[str, object]] = []
    real_update, real_act = agents.update, agents.sample_actions

    def update(agent, batch):
        events.append(("update", type(agent).__name__))
        return real_update(agent, batch)

    def act(agent, obs):
        agent, action = real_act(agent, obs)
        events.append(("act", np.array(action)))
        return agent, action

    monkeypatch.setattr(agents, "update", update)
    monkeypatch.setattr(agents, "sample_actions", act)
    run_dir = run_to_end(loop_spec(), tmp_path / "run", stop_at=19, monkeypatch=monkeypatch)
    kinds = [k for k, _ in events]
    # 20 Cal-QL pre-training updates, 18 env steps of the policy with no update, then act + update per step
    assert kinds[:20] == ["update"] * 20 and {v for k, v in events[:20]} == {"CalQLAgent"}
    assert kinds[20:38] == ["act"] * 18
    assert kinds[38:40] == ["act", "update"] and events[39][1] == "Agent"  # RLPD's learner from step 19
    ev, tr = pd.read_csv(run_dir.path / "eval.csv"), pd.read_csv(run_dir.path / "train.csv")
    assert list(ev["step"]) == [-20, 0, 30]
    assert list(tr["step"]) == [-10, 0, 20, 30]  # no row in the warm-up (nothing trained), then RLPD's
    online = tr[tr["step"] > 0]
    assert online["q_mean_offline"].isna().all() and online["cql_penalty"].isna().all()  # no offline row
    assert tr.loc[tr["step"] <= 0, "cql_penalty"].notna().all()
    assert run_dir.read_status()["step"] == 30 and not run_dir.checkpoint_dir.exists()


def test_the_warmup_buffer_holds_the_policys_actions(tmp_path, minari_store, monkeypatch):
    acted: list[np.ndarray] = []
    real_act = agents.sample_actions

    def act(agent, obs):
        agent, action = real_act(agent, obs)
        acted.append(np.array(action))
        return agent, action

    monkeypatch.setattr(agents, "sample_actions", act)
    run_dir = RunDir(tmp_path / "run")
    run_dir.write_spec(loop_spec())
    real = train.check_finite

    def stop_at_first_online_update(metrics, step):
        if step == 19:
            train.request_stop()
        real(metrics, step)

    monkeypatch.setattr(train, "check_finite", stop_at_first_online_update)
    with pytest.raises(KeyboardInterrupt):
        train.run(loop_spec(), run_dir)
    train._stop_requested.clear()
    with np.load(run_dir.checkpoint_dir / "buffer.npz") as f:
        actions = f["actions"]
    assert len(actions) == 19
    np.testing.assert_array_equal(actions, np.stack(acted[:19]))


def read_logs(run_dir: RunDir) -> tuple[pd.DataFrame, pd.DataFrame]:
    return pd.read_csv(run_dir.path / "eval.csv"), pd.read_csv(run_dir.path / "train.csv")


@pytest.mark.parametrize("pretrain", ["calql", "iql"])
def test_resume_in_every_phase(tmp_path, minari_store, monkeypatch, pretrain):
    spec = loop_spec(wsrl_pretrain=pretrain)
    ref_ev, ref_tr = read_logs(run_to_end(spec, tmp_path / "ref"))
    # stopped in pre-training (its checkpoint holds the Cal-QL / IQL agent): the same run, bit for bit
    ev, tr = read_logs(run_to_end(spec, tmp_path / "pre", stop_at=-10, monkeypatch=monkeypatch))
    pd.testing.assert_frame_equal(tr.drop(columns=["steps_per_s", "wall_time_s", "peak_rss_mb"]),
                                  ref_tr.drop(columns=["steps_per_s", "wall_time_s", "peak_rss_mb"]))
    np.testing.assert_array_equal(ev["normalized_score"], ref_ev["normalized_score"])
    # stopped in fine-tuning (its checkpoint holds the fine-tuning agent): restored into the right template
    run_dir = run_to_end(spec, tmp_path / "online", stop_at=20, monkeypatch=monkeypatch)
    ev, tr = read_logs(run_dir)
    assert list(ev["step"]) == list(ref_ev["step"]) and list(tr["step"]) == list(ref_tr["step"])
    assert run_dir.read_status()["step"] == 30 and not run_dir.checkpoint_dir.exists()


def test_a_tiny_suite_runs_through_rlpd_run_and_report(tmp_path, minari_store):
    rd, out = run_one_run_suite(tmp_path, "wsrl", (
        "name: wsrl\nseeds: 1\n"
        "budget: {steps: 30, eval_every: 30, eval_episodes: 1, log_every: 10, checkpoint_every: 10, "
        "pretrain_steps: 20, pretrain_eval_every: 20, warmup_steps: 18}\n"
        "agent: {hidden_dim: 16, batch_size: 16, cql_n_actions: 4}\n"
        "tasks: [pointmaze-umaze]\nvariants:\n  wsrl: {algo: wsrl, ensemble_size: 4}\n"))
    assert list(pd.read_csv(rd.path / "eval.csv")["step"]) == [-20, 0, 30]
    result = CliRunner().invoke(app, ["report", str(out), "--out", str(tmp_path / "report")])
    assert result.exit_code == 0, result.output


def test_a_variant_budget_and_the_warmup_factor(tmp_path):
    from rlpd_cli import api
    from rlpd_cli.errors import SuiteError
    from rlpd_cli.specs import load_suite

    suite = tmp_path / "s.yaml"
    suite.write_text("name: s\nbudget: {steps: 100, pretrain_steps: 10, warmup_steps: 40}\n"
                     "tasks: [pointmaze-umaze]\nvariants:\n  wsrl: {algo: wsrl}\n"
                     "  cold: {algo: wsrl, budget: {warmup_steps: 0}, label: WSRL without warm-up}\n"
                     "  rlpd: {budget: {steps: 50}}\n")
    runs = {r.spec.variant: r.spec for r in api.plan(suite, tmp_path / "out")}
    assert (runs["wsrl"].budget.warmup_steps, runs["cold"].budget.warmup_steps) == (40, 0)
    assert runs["cold"].label == "WSRL without warm-up" and runs["cold"].agent == runs["wsrl"].agent
    assert (runs["rlpd"].budget.steps, runs["rlpd"].budget.warmup_steps, runs["rlpd"].budget.pretrain_steps) == \
        (50, None, 0)  # its own steps; the wsrl-only fields left out of its run id
    # `rlpd ablate --factor warmup`: each level a WSRL variant with its own budget.warmup_steps
    wsrl_suite = load_suite(suite, overrides=["agent.algo=wsrl"])
    levels = {r.spec.variant: r.spec for r in api.plan_ablation(wsrl_suite, ["warmup"], ["0,5000"], tmp_path / "a")}
    assert {v: s.budget.warmup_steps for v, s in levels.items()} == {"warmup=0": 0, "warmup=5000": 5000}
    assert levels["warmup=0"].factors == {"warmup": "0"} and levels["warmup=0"].run_id == runs["cold"].run_id
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: s\ntasks: [pointmaze-umaze]\nvariants:\n  w:\n    algo: wsrl\n    budget:\n"
                   "      warmup_step: 10\n")
    with pytest.raises(SuiteError, match=r"bad.yaml:7: budget.warmup_step .*did you mean 'warmup_steps'"):
        load_suite(bad)
    bad.write_text("name: s\ntasks: [pointmaze-umaze]\nvariants:\n  w: {algo: wsrl, budget: 5}\n")
    with pytest.raises(SuiteError, match="budget: must be a mapping"):
        load_suite(bad)


def test_the_cost_benchmark_times_every_phase_at_the_suites_own_settings(tmp_path):
    from benchmarks.speed import learner_cost_per_phase as module

    suite = tmp_path / "s.yaml"
    suite.write_text("name: s\nbudget: {steps: 100, start_training: 30, pretrain_steps: 10, warmup_steps: 40}\n"
                     "agent: {hidden_dim: 8, batch_size: 4, utd: 2, cql_n_actions: 2}\n"
                     "tasks: [pointmaze-umaze]\nvariants:\n  rlpd: {}\n  calql: {algo: calql}\n"
                     "  wsrl: {algo: wsrl}\n  iql: {algo: iql_finetune}\n"
                     "  o2o: {algo: off2on, num_agents: 2, ratio_batch_size: 4}\n")
    result = module.main([str(suite), "--calls", "1", "--rounds", "1"])
    rows = {(r["variant"], r["phase"]): r for r in result["rows"]}
    assert set(rows) == {("rlpd", "online"), ("calql", "pre-training"), ("calql", "online"),
                         ("wsrl", "pre-training"), ("wsrl", "online"), ("iql", "pre-training"), ("iql", "online"),
                         ("o2o", "pre-training"), ("o2o", "online")}
    # the calls a run makes: pre-training steps, then one per env step after the warm-up
    assert {k: r["calls"] for k, r in rows.items()} == {
        ("rlpd", "online"): 70, ("calql", "pre-training"): 10, ("calql", "online"): 100,
        ("wsrl", "pre-training"): 10, ("wsrl", "online"): 60, ("iql", "pre-training"): 10, ("iql", "online"): 100,
        ("o2o", "pre-training"): 10, ("o2o", "online"): 100}
    # Off2On's pre-training is its own agent (CQL members, not the fine-tuning ensemble) on N·B rows
    o2o_pre, o2o_on = rows[("o2o", "pre-training")], rows[("o2o", "online")]
    assert (o2o_pre["pretraining_agent"], o2o_pre["rows"]) == (True, 8)
    assert (o2o_on["pretraining_agent"], o2o_on["rows"]) == (False, 4)
    pre = rows[("wsrl", "pre-training")]
    assert (pre["learner"], pre["critics"], pre["layer_norm"], pre["utd"]) == ("calql", 10, True, 1)  # its own critic
    assert rows[("wsrl", "online")]["utd"] == 4 and rows[("calql", "online")]["critics"] == 2
    for r in rows.values():
        assert r["s_per_call"] > 0 and r["hours"] == pytest.approx(r["s_per_call"] * r["calls"] / 3600)
        assert r["recompiles"] == 0  # the timed calls reuse the compiled update
    assert result["hours_per_run"]["pointmaze-umaze/wsrl"] == pytest.approx(
        rows[("wsrl", "pre-training")]["hours"] + rows[("wsrl", "online")]["hours"])
