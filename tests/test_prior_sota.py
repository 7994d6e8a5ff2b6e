"""IQL + fine-tuning and BC (issue 11): the IQL math, one compile, the two-phase run loop with negative steps,
resume in either phase, BC on a real generated dataset, run-id stability, and the report on negative steps."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

from rlpd_cli import agents, train
from rlpd_cli.agents import bc, iql
from rlpd_cli.errors import SuiteError
from rlpd_cli.plan import plan_suite
from rlpd_cli.report import build_report
from rlpd_cli.report.curves import first_step_reaching, task_curve
from rlpd_cli.report.synthetic import write_run
from rlpd_cli.results import RunDir
from rlpd_cli.specs import AgentConfig, Budget, RunSpec, TaskEntry, load_suite, resolve_agent

OBS, ACT = 3, 2
TINY_IQL = resolve_agent([{"hidden_dim": 16, "batch_size": 8, "utd": 2}], {"algo": "iql_finetune"})
TINY_BC = resolve_agent([{"hidden_dim": 16, "batch_size": 8, "utd": 2}], {"algo": "bc"})


def make_batch(config: AgentConfig, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    u, b = config.utd, config.batch_size
    return {"observations": rng.normal(size=(u, b, OBS)).astype(np.float32),
            "actions": rng.uniform(-1, 1, size=(u, b, ACT)).astype(np.float32),
            "rewards": rng.normal(size=(u, b)).astype(np.float32),
            "masks": np.ones((u, b), np.float32),
            "next_observations": rng.normal(size=(u, b, OBS)).astype(np.float32)}


# --------------------------------------------------------------------------------------------------------
# The IQL math
# --------------------------------------------------------------------------------------------------------

def test_expectile_loss_matches_a_hand_computation():
    diff = jnp.array([1.0, -2.0, 3.0])
    # tau 0.7: positive errors weigh 0.7, negative 0.3: (0.7·1 + 0.3·4 + 0.7·9) / 3
    assert float(iql.expectile_loss(diff, 0.7)) == pytest.approx((0.7 + 1.2 + 6.3) / 3)
    assert float(iql.expectile_loss(diff, 0.5)) == pytest.approx(0.5 * float(jnp.mean(diff**2)))


@pytest.mark.parametrize(("tau", "expected"), [(0.5, "mean"), (0.999, "max")])
def test_expectile_minimiser_is_the_mean_at_one_half_and_tends_to_the_max(tau, expected):
    x = jnp.array([0.0, 1.0, 2.0, 7.0])
    grid = jnp.linspace(-1.0, 8.0, 9001)
    losses = jax.vmap(lambda v: iql.expectile_loss(x - v, tau))(grid)
    v_star = float(grid[jnp.argmin(losses)])
    if expected == "mean":
        assert v_star == pytest.approx(2.5, abs=1e-3)
    else:
        assert 6.5 < v_star <= 7.0  # the 0.999-expectile sits just below the max


def test_awr_weights_are_exponentiated_advantages_clipped_at_the_max():
    adv = jnp.array([-1.0, 0.0, 0.1, 5.0])
    w = iql.awr_weights(adv, beta=3.0, max_weight=100.0)
    np.testing.assert_allclose(np.asarray(w), [np.exp(-3.0), 1.0, np.exp(0.3), 100.0], rtol=1e-6)


@pytest.mark.parametrize("config", [TINY_IQL, TINY_BC], ids=["iql", "bc"])
def test_update_is_one_compile_across_calls_and_checkpoint_loads(config, tmp_path):
    module = agents.family(config)
    agent = agents.create_agent(config, OBS, ACT, seed=0)
    before = module.update._cache_size()
    for i in range(3):
        agent, metrics = agents.update(agent, make_batch(config, seed=i))
    assert module.update._cache_size() == before + 1
    assert all(np.isfinite(float(v)) and v.dtype == jnp.float32 for v in metrics.values())
    assert int(agent.step) == 3
    assert not any(getattr(x, "weak_type", False) for x in jax.tree.leaves(agent))
    agents.save_agent(agent, tmp_path / "a.msgpack")
    loaded = agents.load_agent(agents.create_agent(config, OBS, ACT, seed=1), tmp_path / "a.msgpack")
    np.testing.assert_array_equal(agents.eval_actions(loaded, np.ones(OBS)), agents.eval_actions(agent, np.ones(OBS)))
    loaded, _ = agents.update(loaded, make_batch(config, seed=9))
    assert module.update._cache_size() == before + 1  # a restored agent hits the same compiled update


def test_iql_policy_is_the_official_gaussian_with_tanh_mean_and_clipped_samples():
    agent = iql.create_agent(TINY_IQL, OBS, ACT, seed=0)
    assert agent.actor.params["log_std"].shape == (ACT,)  # state-independent log std
    obs = np.random.default_rng(0).normal(size=(256, OBS)).astype(np.float32)
    mean = iql.eval_actions(agent, obs)
    assert np.all(np.abs(mean) < 1.0)  # tanh on the mean
    agent, actions = iql.sample_actions(agent, obs)
    assert np.all(np.abs(actions) <= 1.0) and np.any(np.abs(actions) == 1.0)  # std 1 at init: some clipped


def test_bc_likelihood_stays_finite_for_actions_on_the_bounds():
    config = TINY_BC
    agent = bc.create_agent(config, OBS, ACT, seed=0)
    batch = make_batch(config)
    batch["actions"][:, :, 0] = 1.0
    batch["actions"][:, :, 1] = -1.0
    agent, metrics = bc.update(agent, batch)
    assert np.isfinite(float(metrics["actor_loss"]))

