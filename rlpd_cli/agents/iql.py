"""IQL + fine-tuning (Kostrikov, Nair, Levine, ICLR 2022, "Offline RL with Implicit Q-Learning"): the paper's
"prior SoTA" on AntMaze and Adroit. The same surface as sac.py (`create_agent`, `update`, `sample_actions`,
`eval_actions`); train.py runs it for budget.pretrain_steps gradient steps on the offline data, then online
with the offline data kept in the replay buffer (the official train_finetune.py recipe).

One `update` = U minibatches in a `lax.scan` (U = utd, 1 in IQL), each doing, in the official order:

    V:      min_ψ E[L_τ(min_i Q'_i(s, a) − V_ψ(s))],       L_τ(u) = |τ − 1(u < 0)|·u²   (expectile τ)
    actor:  max_φ E[w · log π_φ(a|s)],  w = min(exp(β·(min_i Q'_i(s, a) − V_ψ(s))), w_max)   (AWR, new V)
    Q:      min_θ E[(r + γ·mask·V_ψ(s') − Q_θi(s, a))²]   for both critics (new V)
    target: θ' ← (1 − τ_polyak)·θ' + τ_polyak·θ

Q' is the Polyak target of the twin critic, as in the official learner.py. The policy is the official
Gaussian with tanh on the mean and a state-independent log σ (networks.GaussianPolicy).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from rlpd_cli.agents.config import AgentConfig
from rlpd_cli.agents.networks import CriticEnsemble, GaussianPolicy, ValueNet, gaussian_log_prob, sample_gaussian_in_box
from rlpd_cli.agents.sac import BATCH_KEYS, Batch, Params, TrainState, _as_batch, _check_batch


class IQLAgent(struct.PyTreeNode):
    """The whole IQL learner state as one pytree. `config`, `obs_dim`, `act_dim` are static."""

    actor: TrainState
    critic: TrainState  # twin Q: a CriticEnsemble with ensemble_size members
    target_critic: TrainState  # params only
    value: TrainState
    rng: jax.Array
    step: jax.Array  # int32: number of `update` calls
    config: AgentConfig = struct.field(pytree_node=False)
    obs_dim: int = struct.field(pytree_node=False)
    act_dim: int = struct.field(pytree_node=False)


@dataclass(frozen=True)
class Nets:
    actor: GaussianPolicy
    critic: CriticEnsemble
    value: ValueNet
    actor_tx: optax.GradientTransformation
    critic_tx: optax.GradientTransformation
    value_tx: optax.GradientTransformation


@functools.cache
def networks(config: AgentConfig, act_dim: int) -> Nets:
    hidden = (config.hidden_dim,) * config.num_layers
    actor_lr: Any = config.actor_lr
    if config.actor_lr_cosine_steps > 0:
        actor_lr = optax.cosine_decay_schedule(config.actor_lr, config.actor_lr_cosine_steps)
    return Nets(
        actor=GaussianPolicy(act_dim, hidden, config.actor_dropout, config.kernel_init),
        critic=CriticEnsemble(config.ensemble_size, hidden, config.critic_layer_norm, kernel_init=config.kernel_init),
        value=ValueNet(hidden, config.critic_layer_norm, config.kernel_init),
        actor_tx=optax.adam(actor_lr),
        critic_tx=optax.adam(config.critic_lr),
        value_tx=optax.adam(config.value_lr),
    )


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _init(config: AgentConfig, obs_dim: int, act_dim: int, key: jax.Array) -> dict[str, Any]:
    nets = networks(config, act_dim)
    key, k_actor, k_critic, k_value = jax.random.split(key, 4)
    obs = jnp.zeros((1, obs_dim), jnp.float32)
    act = jnp.zeros((1, act_dim), jnp.float32)
    actor = nets.actor.init(k_actor, obs)["params"]
    critic = nets.critic.init(k_critic, obs, act)["params"]
    value = nets.value.init(k_value, obs)["params"]
    return dict(
        actor=TrainState(actor, nets.actor_tx.init(actor)),
        critic=TrainState(critic, nets.critic_tx.init(critic)),
        target_critic=TrainState(jax.tree.map(jnp.copy, critic), ()),
        value=TrainState(value, nets.value_tx.init(value)),
        rng=key,
        step=jnp.zeros((), jnp.int32),
    )


def create_agent(config: AgentConfig, obs_dim: int, act_dim: int, seed: int) -> IQLAgent:
    state = _init(config, obs_dim, act_dim, jax.random.PRNGKey(seed))
    return IQLAgent(**state, config=config, obs_dim=obs_dim, act_dim=act_dim)


# ---------------------------------------------------------------------------------------------------------
# The math
# ---------------------------------------------------------------------------------------------------------

def expectile_loss(diff: jax.Array, expectile: float) -> jax.Array:
    """mean of L_τ(u) = |τ − 1(u < 0)|·u² over u = target − prediction (τ = 0.5: half the squared error)."""
    weight = jnp.where(diff < 0, 1.0 - expectile, expectile)
    return jnp.mean(weight * diff**2)


def awr_weights(advantages: jax.Array, beta: float, max_weight: float) -> jax.Array:
    """w = min(exp(β·A), w_max): exponentiated advantages, clipped so one sample cannot dominate."""
    return jnp.minimum(jnp.exp(beta * advantages), max_weight)


def iql_step(nets: Nets, config: AgentConfig, agent_parts: tuple[TrainState, TrainState, TrainState, TrainState],
             batch: Batch, key: jax.Array) -> tuple[tuple[TrainState, ...], dict[str, jax.Array]]:
    """One IQL gradient step on one minibatch: V, then the actor and Q with the new V, then the target."""
    actor, critic, target, value = agent_parts
    obs, actions = batch["observations"], batch["actions"]
    target_q = nets.critic.apply({"params": target.params}, obs, actions).min(axis=0)

    def value_loss_fn(params: Params) -> tuple[jax.Array, jax.Array]:
        v = nets.value.apply({"params": params}, obs)
        return expectile_loss(target_q - v, config.expectile), v

    (value_loss, v), grads = jax.value_and_grad(value_loss_fn, has_aux=True)(value.params)
    updates, opt_state = nets.value_tx.update(grads, value.opt_state, value.params)
    value = TrainState(optax.apply_updates(value.params, updates), opt_state)

    v_new = nets.value.apply({"params": value.params}, obs)
    advantages = target_q - v_new
    weights = jax.lax.stop_gradient(awr_weights(advantages, config.awr_beta, config.awr_max_weight))

    def actor_loss_fn(params: Params) -> jax.Array:
        mean, log_std = nets.actor.apply({"params": params}, obs, training=True, rngs={"dropout": key})
        return -jnp.mean(weights * gaussian_log_prob(actions, mean, log_std))

    actor_loss, grads = jax.value_and_grad(actor_loss_fn)(actor.params)
    updates, opt_state = nets.actor_tx.update(grads, actor.opt_state, actor.params)
    actor = TrainState(optax.apply_updates(actor.params, updates), opt_state)

    # y = r + γ·mask·V_ψ(s')
    next_v = nets.value.apply({"params": value.params}, batch["next_observations"])
    y = jax.lax.stop_gradient(batch["rewards"] + config.discount * batch["masks"] * next_v)

    def critic_loss_fn(params: Params) -> tuple[jax.Array, jax.Array]:
        qs = nets.critic.apply({"params": params}, obs, actions)
        return jnp.mean((qs - y[None]) ** 2), qs

    (critic_loss, qs), grads = jax.value_and_grad(critic_loss_fn, has_aux=True)(critic.params)
    updates, opt_state = nets.critic_tx.update(grads, critic.opt_state, critic.params)
    critic = TrainState(optax.apply_updates(critic.params, updates), opt_state)
    target = target.replace(params=optax.incremental_update(critic.params, target.params, config.tau))
    info = {"critic_loss": critic_loss, "q_mean": qs.mean(), "q_max": qs.max(), "target_q_mean": y.mean(),
            "value_loss": value_loss, "v_mean": v.mean(), "actor_loss": actor_loss,
            "advantage_mean": advantages.mean(), "awr_weight_mean": weights.mean(),
            "awr_clipped_frac": jnp.mean(weights >= config.awr_max_weight)}
    return (actor, critic, target, value), info


@functools.partial(jax.jit, donate_argnums=0)
def update(agent: IQLAgent, batch: Batch) -> tuple[IQLAgent, dict[str, jax.Array]]:
    """U IQL gradient steps (lax.scan over the leading axis of `batch`, shaped [utd, batch_size, ...])."""
    config = agent.config
    nets = networks(config, agent.act_dim)
    batch = {k: jnp.asarray(batch[k], jnp.float32) for k in BATCH_KEYS}
    _check_batch(batch, config, agent.obs_dim, agent.act_dim)
    rng, step_key = jax.random.split(agent.rng)
    keys = jax.random.split(step_key, config.utd)

    def body(parts, xs):
        minibatch, key = xs
        return iql_step(nets, config, parts, minibatch, key)

    parts = (agent.actor, agent.critic, agent.target_critic, agent.value)
    (actor, critic, target, value), infos = jax.lax.scan(body, parts, (batch, keys))
    metrics = {k: (v.max() if k == "q_max" else v.mean()) for k, v in infos.items()}
    new_agent = agent.replace(actor=actor, critic=critic, target_critic=target, value=value, rng=rng,
                              step=agent.step + 1)
    return new_agent, {k: v.astype(jnp.float32) for k, v in metrics.items()}


# ---------------------------------------------------------------------------------------------------------
# Acting
# ---------------------------------------------------------------------------------------------------------

@functools.partial(jax.jit, static_argnums=(0, 1))
def _sample(config: AgentConfig, act_dim: int, actor_params: Params, rng: jax.Array,
            observations: jax.Array) -> tuple[jax.Array, jax.Array]:
    rng, key = jax.random.split(rng)
    mean, log_std = networks(config, act_dim).actor.apply({"params": actor_params}, observations)
    return rng, sample_gaussian_in_box(key, mean, log_std)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _mode(config: AgentConfig, act_dim: int, actor_params: Params, observations: jax.Array) -> jax.Array:
    mean, _ = networks(config, act_dim).actor.apply({"params": actor_params}, observations)
    return mean


def sample_actions(agent: IQLAgent, observations: np.ndarray) -> tuple[IQLAgent, np.ndarray]:
    obs, single = _as_batch(observations, agent.obs_dim)
    rng, actions = _sample(agent.config, agent.act_dim, agent.actor.params, agent.rng, obs)
    actions = np.asarray(actions)
    return agent.replace(rng=rng), (actions[0] if single else actions)


def eval_actions(agent: IQLAgent, observations: np.ndarray) -> np.ndarray:
    """The deterministic action: the policy mean tanh(μ(s))."""
    obs, single = _as_batch(observations, agent.obs_dim)
    actions = np.asarray(_mode(agent.config, agent.act_dim, agent.actor.params, obs))
    return actions[0] if single else actions


__all__ = ["IQLAgent", "awr_weights", "create_agent", "eval_actions", "expectile_loss", "iql_step", "networks",
           "sample_actions", "update"]
