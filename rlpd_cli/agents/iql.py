"""IQL + fine-tuning (Kostrikov, Nair, Levine, ICLR 2022, "Offline RL with Implicit Q-Learning"): the paper's
"prior SoTA" on AntMaze and Adroit. A learner of the kit's contract (kit.Learner: `create_agent`, `update`,
`sample_actions`, `eval_actions`, `TRAIN_METRICS`); train.py runs it for budget.pretrain_steps gradient steps on the offline data, then online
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
import optax
from flax import struct

from rlpd_cli.agents import kit
from rlpd_cli.agents.config import AgentConfig
from rlpd_cli.agents.kit import Acting, Batch, Params, TrainState
from rlpd_cli.agents.networks import CriticEnsemble, GaussianPolicy, ValueNet, gaussian_log_prob, sample_gaussian_in_box

# the metrics of `update` (all of them go to train.csv)
TRAIN_METRICS = ("critic_loss", "actor_loss", "q_mean", "q_max", "target_q_mean", "value_loss", "v_mean",
                 "advantage_mean", "awr_weight_mean", "awr_clipped_frac")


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
    critic_hidden = (config.hidden_dim,) * (config.critic_num_layers or config.num_layers)  # Q and V
    actor_lr: Any = config.actor_lr
    if config.actor_lr_cosine_steps > 0:
        actor_lr = optax.cosine_decay_schedule(config.actor_lr, config.actor_lr_cosine_steps)
    return Nets(
        actor=GaussianPolicy(act_dim, hidden, config.actor_dropout, config.kernel_init),
        critic=CriticEnsemble(critic_hidden, config.critic_layer_norm, kernel_init=config.kernel_init,
                              num=config.ensemble_size),
        value=ValueNet(critic_hidden, config.critic_layer_norm, config.kernel_init),
        actor_tx=optax.adam(actor_lr),
        critic_tx=optax.adam(config.critic_lr),
        value_tx=optax.adam(config.value_lr),
    )


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _init(config: AgentConfig, obs_dim: int, act_dim: int, key: jax.Array) -> dict[str, Any]:
    nets = networks(config, act_dim)
    key, k_actor, k_critic, k_value = jax.random.split(key, 4)
    obs, _ = kit.example_inputs(obs_dim, act_dim)
    return dict(**kit.actor_critic_states(nets, k_actor, k_critic, obs_dim, act_dim),
                value=kit.fresh_state(nets.value, nets.value_tx, k_value, obs),
                rng=key, step=jnp.zeros((), jnp.int32))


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
    batch = kit.prepare_batch(batch, agent)
    rng, step_key = jax.random.split(agent.rng)
    keys = jax.random.split(step_key, config.utd)

    def body(parts, xs):
        minibatch, key = xs
        return iql_step(nets, config, parts, minibatch, key)

    parts = (agent.actor, agent.critic, agent.target_critic, agent.value)
    (actor, critic, target, value), infos = jax.lax.scan(body, parts, (batch, keys))
    new_agent = agent.replace(actor=actor, critic=critic, target_critic=target, value=value, rng=rng,
                              step=agent.step + 1)
    return new_agent, kit.float32_metrics(kit.scan_metrics(infos))


# ---------------------------------------------------------------------------------------------------------
# Acting: a ~ N(tanh(μ(s)), σ²) clipped to [-1, 1] to explore; the mean tanh(μ(s)) to evaluate
# ---------------------------------------------------------------------------------------------------------

acting = Acting(lambda config, act_dim: networks(config, act_dim).actor, draw=sample_gaussian_in_box,
                mode=lambda mean: mean)
sample_actions, eval_actions = acting.sample_actions, acting.eval_actions


__all__ = ["TRAIN_METRICS", "IQLAgent", "acting", "awr_weights", "create_agent", "eval_actions", "expectile_loss",
           "iql_step", "networks", "sample_actions", "update"]
