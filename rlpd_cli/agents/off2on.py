"""Off2On (Lee et al., CoRL 2021, "Offline-to-Online RL via Balanced Replay and Pessimistic Q-Ensemble").

A pessimistic Q-ensemble of N = num_agents independently initialised CQL agents (each a tanh-Gaussian actor
π_i, twin critics Q_i1, Q_i2 and their targets), stacked on a leading axis N and trained together:

1. **Pre-training** (budget.pretrain_steps, the agent's `finetuning` False): each member is CQL on its own
   offline minibatch (the batch holds N·B rows): calql.py's `critic_step` with the bound off (plain CQL,
   importance-sampled logsumexp, no entropy in the backup: the official CQL's min_q_version 3,
   deterministic_backup), and CQL's actor step: max_φ E[min_j Q_ij(s, ã) − α_i log π_i(ã|s)], behaviour cloning
   (α_i log π_i(ã|s) − log π_i(a_data|s)) for the first cql_bc_steps steps, each member with its own α_i.
2. **Fine-tuning** (`warm_start`): the N members act and learn as one ensemble policy, by SAC without the
   CQL term, on balanced replay (data/balanced.py):

       π(·|s) = tanh N(μ̄, σ̄²),  μ̄ = mean_i μ_i(s),  σ̄² = mean_i (μ_i² + σ_i²) − μ̄²     (moment-matched mixture)
       y_i = r + γ·mask·(min_j Q'_ij(s', ã') − α log π(ã'|s')),   ã' ~ π(·|s')        (per member i)
       L_Q = Σ_i Σ_j mean_b (Q_ij(s, a) − y_i)²
       L_π = mean_b [α log π(ã|s) − mean_i min_j Q_ij(s, ã)],   ã ~ π(·|s)             (gradient into every π_i)
       L_α = −mean_b [log α · (log π(ã|s) + H̄)]                                          (one α, from α = 1)

   and the density-ratio network w(s, a) = relu(f_ψ(s, a)) (d_on / d_off, trained on ratio_batch_size
   offline and online rows drawn uniformly), by the Jensen–Shannon form of the f-divergence bound:

       L_w = mean_off[−log(2 / (w + 1))] − mean_on[log(2w / (w + 1))]

   whose new priorities for the rows of the RL minibatch are w(s, a)^(1/T) / mean_off w^(1/T), clipped to
   [1e-3, 1e3] (`priorities`, read back by the sampler after each update).

All losses of one gradient step are taken at the parameters before it (the official trainer computes them
all, then steps each optimiser). Fine-tuning starts with fresh optimiser states, the targets set to the
critics, and α = init_temperature (the official fine-tuning loads only the networks' weights). Where this
differs from the official code, and each value's source: docs/learners.md, "Off2On".
"""

from __future__ import annotations

import functools
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from rlpd_cli.agents import calql, kit
from rlpd_cli.agents.config import AgentConfig
from rlpd_cli.agents.kit import Acting, Batch, ObsDim, Params, TrainState
from rlpd_cli.agents.networks import (
    KERNEL_INITS,
    LOG_STD_MAX,
    LOG_STD_MIN,
    Temperature,
    sample_tanh_normal,
    tanh_normal_log_prob,
)
from rlpd_cli.batch import BATCH_KEYS

TRAIN_METRICS = ("critic_loss", "actor_loss", "temperature", "q_mean", "q_max", "entropy", "target_q_mean",
                 "td_loss", "cql_penalty", "ratio_loss", "ratio_offline", "ratio_online", "priority_mean",
                 "online_frac")
# the batch keys of a fine-tuning batch besides BATCH_KEYS (data/balanced.py BalancedSampler)
RATIO_KEYS = ("ratio_offline_observations", "ratio_offline_actions", "ratio_online_observations",
              "ratio_online_actions")
PRIORITY_MIN, PRIORITY_MAX = 1e-3, 1e3  # official new_priority.clamp(0.001, 1000)
RATIO_EPS = 1e-10  # official + 1e-10 inside the logs and the normalisation


class Off2OnAgent(struct.PyTreeNode):
    """N members on a leading axis of `actor`, `critic`, `target_critic` and `cql_multiplier`; the temperature
    is per member ([N]) while pre-training and one α while fine-tuning; `ratio` is the density-ratio network;
    `priorities` [utd, B] the last update's new priorities of its RL rows (fine-tuning)."""

    actor: TrainState
    critic: TrainState
    target_critic: TrainState
    temperature: TrainState
    cql_multiplier: TrainState
    ratio: TrainState
    priorities: jax.Array
    rng: jax.Array
    step: jax.Array
    critic_step: jax.Array
    config: AgentConfig = struct.field(pytree_node=False)
    obs_dim: int = struct.field(pytree_node=False)
    act_dim: int = struct.field(pytree_node=False)
    finetuning: bool = struct.field(pytree_node=False, default=False)


# ---------------------------------------------------------------------------------------------------------
# Networks
# ---------------------------------------------------------------------------------------------------------

@functools.cache
def member_config(config: AgentConfig) -> AgentConfig:
    """One member as calql.py's plain CQL: twin critics, min over both, no Monte-Carlo bound, no max backup,
    no entropy in the backup (the official CQL's deterministic_backup)."""
    fields = config.model_dump()
    fields.update(algo="calql", buffer="symmetric", ensemble_size=2, num_min_qs=2, calql_bound=False,
                  cql_max_target_backup=False, backup_entropy=False, utd=1)
    return AgentConfig(**fields)


class RatioNet(nn.Module):
    """w(s, a) = relu(f_ψ(s, a)): an MLP on [s, a], its output bias starting at 1 (official
    weight_net.last_fc.bias.data.fill_(1.0)), so every row starts at ratio 1."""

    hidden_dims: tuple[int, ...]
    kernel_init: str

    @nn.compact
    def __call__(self, observations: jax.Array, actions: jax.Array) -> jax.Array:
        x = jnp.concatenate([observations, actions], axis=-1)
        for size in self.hidden_dims:
            x = nn.relu(nn.Dense(size, kernel_init=KERNEL_INITS[self.kernel_init])(x))
        x = nn.Dense(1, kernel_init=KERNEL_INITS[self.kernel_init], bias_init=nn.initializers.ones)(x)
        return nn.relu(x[..., 0])


@functools.cache
def ratio_net(config: AgentConfig) -> tuple[RatioNet, optax.GradientTransformation]:
    return RatioNet((config.hidden_dim,) * 2, config.kernel_init), optax.adam(config.ratio_lr)


@functools.cache
def finetune_txs(config: AgentConfig) -> tuple[optax.GradientTransformation, optax.GradientTransformation]:
    """The fine-tuning's actor and temperature optimisers (official: both at --policy_lr)."""
    actor_lr = config.finetune_actor_lr or config.actor_lr
    temp_lr = config.finetune_actor_lr or config.temp_lr
    return optax.adam(actor_lr), optax.adam(temp_lr)


def ensemble_moments(means: jax.Array, log_stds: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(μ̄, log σ̄) of the Gaussian matching the mixture of N members' N(μ_i, σ_i²): means, log_stds [N, ..., A].
    σ̄ is clipped to [e^-20, e^2] as the official ParallelTanhGaussianPolicy clamps it."""
    mean = means.mean(axis=0)
    var = (means ** 2 + jnp.exp(2 * log_stds)).mean(axis=0) - mean ** 2
    std = jnp.clip(jnp.sqrt(jnp.maximum(var, 0.0)), np.exp(LOG_STD_MIN), np.exp(LOG_STD_MAX))
    return mean, jnp.log(std)


class EnsemblePolicy:
    """The ensemble's policy: `apply({"params": stacked member params}, obs)` → (μ̄, log σ̄), as a member's
    `apply` returns (μ, log σ) (so kit.Acting acts with it)."""

    def __init__(self, member: Any):
        self.member = member

    def apply(self, variables: dict[str, Params], observations: jax.Array) -> tuple[jax.Array, jax.Array]:
        means, log_stds = jax.vmap(lambda p: self.member.apply({"params": p}, observations))(variables["params"])
        return ensemble_moments(means, log_stds)


@functools.cache
def ensemble_policy(config: AgentConfig, act_dim: int) -> EnsemblePolicy:
    return EnsemblePolicy(calql.networks(member_config(config), act_dim).actor)


def _fresh_temperature(config: AgentConfig) -> TrainState:
    module, (_, temp_tx) = Temperature(config.init_temperature), finetune_txs(config)
    return kit.fresh_state(module, temp_tx, jax.random.PRNGKey(0))  # no draw: log α = log init_temperature


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _init(config: AgentConfig, obs_dim: int, act_dim: int, finetuning: bool, key: jax.Array) -> dict[str, Any]:
    nets = calql.networks(member_config(config), act_dim)
    mult_module, mult_tx = calql.multiplier(member_config(config))
    key, k_members, k_ratio = jax.random.split(key, 3)

    def member(k: jax.Array) -> dict[str, TrainState]:
        k_actor, k_critic, k_temp, k_mult = jax.random.split(k, 4)
        return dict(**kit.actor_critic_states(nets, k_actor, k_critic, obs_dim, act_dim),
                    temperature=kit.fresh_state(nets.temperature, nets.temp_tx, k_temp),
                    cql_multiplier=kit.fresh_state(mult_module, mult_tx, k_mult))

    members = jax.vmap(member)(jax.random.split(k_members, config.num_agents))
    module, tx = ratio_net(config)
    obs, act = kit.example_inputs(obs_dim, act_dim)
    state = dict(**members, ratio=kit.fresh_state(module, tx, k_ratio, obs, act),
                 priorities=jnp.zeros((config.utd, config.batch_size), jnp.float32),
                 rng=key, step=jnp.zeros((), jnp.int32), critic_step=jnp.zeros((), jnp.int32))
    if finetuning:
        state = _finetune_states(config, state)
    return state


def _finetune_states(config: AgentConfig, state: dict[str, Any]) -> dict[str, Any]:
    """What fine-tuning starts from: the networks as they are, fresh optimiser states (official: new Adams),
    θ' = θ (official target_qf.load_state_dict(qf.state_dict())), one α at init_temperature."""
    actor_tx, _ = finetune_txs(config)
    nets = calql.networks(member_config(config), 1)
    module, tx = ratio_net(config)
    actor, critic = state["actor"], state["critic"]
    return {**state, "actor": TrainState(actor.params, jax.vmap(actor_tx.init)(actor.params)),
            "critic": TrainState(critic.params, jax.vmap(nets.critic_tx.init)(critic.params)),
            "target_critic": kit.target_copy(critic), "temperature": _fresh_temperature(config),
            "ratio": TrainState(state["ratio"].params, tx.init(state["ratio"].params))}


def create_agent(config: AgentConfig, obs_dim: ObsDim, act_dim: int, seed: int,
                 pretraining: bool = False) -> Off2OnAgent:
    """A fresh agent of the pre-training (pretraining=True) or of the fine-tuning phase (the template a
    fine-tuning checkpoint restores into; a run with no pre-training fine-tunes it from scratch)."""
    obs_dim = kit.agent_obs_dim(config, obs_dim)
    state = _init(config, obs_dim, act_dim, not pretraining, jax.random.PRNGKey(seed))
    return Off2OnAgent(**state, config=config, obs_dim=obs_dim, act_dim=act_dim, finetuning=not pretraining)


def warm_start(pretrained: Off2OnAgent, config: AgentConfig) -> Off2OnAgent:
    """The fine-tuning agent from the pre-trained one (see `_finetune_states`)."""
    fields = {name: getattr(pretrained, name) for name in ("actor", "critic", "target_critic", "temperature",
                                                           "cql_multiplier", "ratio", "priorities", "rng", "step",
                                                           "critic_step")}
    return Off2OnAgent(**_finetune_states(config, fields), config=config, obs_dim=pretrained.obs_dim,
                       act_dim=pretrained.act_dim, finetuning=True)


def pretraining_batch_size(config: AgentConfig) -> int:
    """Rows of a pre-training batch: B for each of the N members (independent agents see their own rows)."""
    return config.num_agents * config.batch_size


def priorities(agent: Off2OnAgent) -> jax.Array:
    return agent.priorities


# ---------------------------------------------------------------------------------------------------------
# The math
# ---------------------------------------------------------------------------------------------------------

def log_alpha_loss(log_alpha: jax.Array, log_pi: jax.Array, target_entropy: float) -> jax.Array:
    """The official (rlkit) temperature loss −mean[log α · (log π + H̄)]: its gradient in log α is H − H̄."""
    return -jnp.mean(log_alpha * jax.lax.stop_gradient(log_pi + target_entropy))


def ratio_loss(w_offline: jax.Array, w_online: jax.Array) -> jax.Array:
    """The Jensen–Shannon f-divergence loss of the density ratio w = d_on / d_off (official ours.py)."""
    f_star = -jnp.log(2.0 / (w_offline + 1.0) + RATIO_EPS)
    f_prime = jnp.log(2.0 * w_online / (w_online + 1.0) + RATIO_EPS)
    return f_star.mean() - f_prime.mean()


def new_priorities(w_rows: jax.Array, w_offline: jax.Array, temperature: float) -> jax.Array:
    """w^(1/T) of the RL rows over the mean w^(1/T) of the ratio batch's offline rows, clipped to [1e-3, 1e3]."""
    scaled = w_rows ** (1.0 / temperature) / (jnp.mean(w_offline ** (1.0 / temperature)) + RATIO_EPS)
    return jnp.clip(scaled, PRIORITY_MIN, PRIORITY_MAX)


def _step_tx(tx: optax.GradientTransformation, state: TrainState, grads: Params) -> TrainState:
    updates, opt_state = tx.update(grads, state.opt_state, state.params)
    return TrainState(optax.apply_updates(state.params, updates), opt_state)


def cql_actor_step(nets: Any, config: AgentConfig, actor: TrainState, temperature: TrainState,
                   critic_params: Params, batch: Batch, key: jax.Array, bc: jax.Array
                   ) -> tuple[TrainState, TrainState, dict[str, jax.Array]]:
    """One member's CQL actor and temperature step (official CQL: α first, then the actor with the new α; the
    actor maximises min_j Q_j, or the data's likelihood while `bc`)."""
    obs = batch["observations"]

    def sample(params: Params) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        mean, log_std = nets.actor.apply({"params": params}, obs)
        actions, log_pi = sample_tanh_normal(key, mean, log_std)
        return actions, log_pi, mean, log_std

    _, log_pi, _, _ = sample(actor.params)
    t_grads = jax.grad(lambda p: log_alpha_loss(p["log_temperature"], log_pi, nets.target_entropy))(
        temperature.params)
    temperature = _step_tx(nets.temp_tx, temperature, t_grads)
    alpha = jnp.exp(temperature.params["log_temperature"])

    def loss_fn(params: Params) -> tuple[jax.Array, jax.Array]:
        actions, log_pi, mean, log_std = sample(params)
        q = nets.critic.apply({"params": critic_params}, obs, actions).min(axis=0)
        data_log_pi = tanh_normal_log_prob(batch["actions"], mean, log_std)
        loss = jnp.mean(alpha * log_pi - jnp.where(bc, data_log_pi, q))
        return loss, -log_pi.mean()

    (loss, entropy), grads = jax.value_and_grad(loss_fn, has_aux=True)(actor.params)
    actor = _step_tx(nets.actor_tx, actor, grads)
    return actor, temperature, {"actor_loss": loss, "entropy": entropy, "temperature": alpha}


def over_members(fn: Any, *stacked: Any) -> Any:
    """fn applied to each member's slice of `stacked` (leading axis N), the results stacked on N.

    On a CPU one member after the other (`lax.map`): a member's CQL step evaluates its twin critics on
    (1 + 3·cql_n_actions)·B rows, whose activations fit the cache one member at a time but not N at once;
    that is 1.4-1.6x faster than `vmap` at the CPU panel's size (docs/results/speed.md, "Off2On"). On an
    accelerator all at once (`vmap`), where the N members' rows fill the device together. The members are
    independent, so both give the same numbers to float rounding (tests/test_off2on.py)."""
    if jax.default_backend() == "cpu":
        return jax.lax.map(lambda xs: fn(*xs), stacked)
    return jax.vmap(fn)(*stacked)


def pretrain_step(config: AgentConfig, act_dim: int, members: dict[str, TrainState], batch: Batch,
                  key: jax.Array, step: jax.Array) -> tuple[dict[str, TrainState], dict[str, jax.Array]]:
    """One CQL step of every member: batch [N, B, ...], members stacked on N (`over_members`)."""
    mcfg = member_config(config)
    nets = calql.networks(mcfg, act_dim)
    bc = step < config.cql_bc_steps

    def one(m: dict[str, TrainState], b: Batch, k: jax.Array) -> tuple[dict[str, TrainState], dict[str, jax.Array]]:
        k_critic, k_actor = jax.random.split(k)
        alpha = jnp.exp(m["temperature"].params["log_temperature"])
        critic, target, mult, info = calql.critic_step(nets, mcfg, m["critic"], m["target_critic"],
                                                       m["cql_multiplier"], m["actor"].params, alpha, b, k_critic)
        actor, temperature, a_info = cql_actor_step(nets, mcfg, m["actor"], m["temperature"], m["critic"].params,
                                                    b, k_actor, bc)
        new = dict(actor=actor, critic=critic, target_critic=target, temperature=temperature, cql_multiplier=mult)
        return new, {**info, **a_info}

    keys = jax.random.split(key, config.num_agents)
    members, infos = over_members(one, members, batch, keys)
    metrics = {k: infos[k].mean() for k in ("critic_loss", "td_loss", "cql_penalty", "q_mean", "target_q_mean",
                                             "actor_loss", "entropy", "temperature")}
    return members, {**metrics, "q_max": infos["q_max"].max()}


def finetune_step(config: AgentConfig, act_dim: int, agent: dict[str, Any], batch: Batch, key: jax.Array
                  ) -> tuple[dict[str, Any], jax.Array, dict[str, jax.Array]]:
    """One SAC step of the ensemble, the density-ratio step and the RL rows' new priorities (module docstring)."""
    nets = calql.networks(member_config(config), act_dim)
    policy = ensemble_policy(config, act_dim)
    actor_tx, temp_tx = finetune_txs(config)
    module, ratio_tx = ratio_net(config)
    k_next, k_pi = jax.random.split(key)
    obs, actions, next_obs = batch["observations"], batch["actions"], batch["next_observations"]
    critic_apply = jax.vmap(lambda p, o, a: nets.critic.apply({"params": p}, o, a), in_axes=(0, None, None))
    log_alpha = agent["temperature"].params["log_temperature"]
    alpha = jnp.exp(log_alpha)

    # y_i = r + γ·mask·(min_j Q'_ij(s', ã') − α log π(ã'|s'))
    next_actions, next_log_pi = sample_tanh_normal(k_next, *policy.apply({"params": agent["actor"].params}, next_obs))
    next_v = critic_apply(agent["target_critic"].params, next_obs, next_actions).min(axis=1)  # [N, B]
    if config.backup_entropy:
        next_v = next_v - alpha * next_log_pi
    y = jax.lax.stop_gradient(batch["rewards"] + config.discount * batch["masks"] * next_v)

    def critic_loss_fn(params: Params) -> tuple[jax.Array, jax.Array]:
        qs = critic_apply(params, obs, actions)  # [N, 2, B]
        return ((qs - y[:, None]) ** 2).mean(axis=-1).sum(), qs

    (c_loss, qs), c_grads = jax.value_and_grad(critic_loss_fn, has_aux=True)(agent["critic"].params)
    critic = TrainState(*_vmapped_step(nets.critic_tx, agent["critic"], c_grads))
    target = agent["target_critic"].replace(
        params=optax.incremental_update(critic.params, agent["target_critic"].params, config.tau))

    def actor_loss_fn(params: Params) -> tuple[jax.Array, jax.Array]:
        new_actions, log_pi = sample_tanh_normal(k_pi, *policy.apply({"params": params}, obs))
        q = critic_apply(agent["critic"].params, obs, new_actions).min(axis=1).mean(axis=0)  # mean_i min_j
        return jnp.mean(alpha * log_pi - q), log_pi

    (a_loss, log_pi), a_grads = jax.value_and_grad(actor_loss_fn, has_aux=True)(agent["actor"].params)
    actor = TrainState(*_vmapped_step(actor_tx, agent["actor"], a_grads))
    t_grads = jax.grad(lambda p: log_alpha_loss(p["log_temperature"], log_pi, nets.target_entropy))(
        agent["temperature"].params)
    temperature = _step_tx(temp_tx, agent["temperature"], t_grads)

    def ratio_fn(params: Params, o: jax.Array, a: jax.Array) -> jax.Array:
        return module.apply({"params": params}, o, a)

    w_off = ratio_fn(agent["ratio"].params, batch["ratio_offline_observations"], batch["ratio_offline_actions"])
    w_on = ratio_fn(agent["ratio"].params, batch["ratio_online_observations"], batch["ratio_online_actions"])
    r_loss, r_grads = jax.value_and_grad(lambda p: ratio_loss(
        ratio_fn(p, batch["ratio_offline_observations"], batch["ratio_offline_actions"]),
        ratio_fn(p, batch["ratio_online_observations"], batch["ratio_online_actions"])))(agent["ratio"].params)
    ratio = _step_tx(ratio_tx, agent["ratio"], r_grads)
    prio = new_priorities(ratio_fn(agent["ratio"].params, obs, actions), w_off, config.ratio_temperature)

    new = dict(actor=actor, critic=critic, target_critic=target, temperature=temperature, ratio=ratio)
    info = {"critic_loss": c_loss, "actor_loss": a_loss, "temperature": alpha, "q_mean": qs.mean(),
            "q_max": qs.max(), "entropy": -log_pi.mean(), "target_q_mean": y.mean(), "ratio_loss": r_loss,
            "ratio_offline": w_off.mean(), "ratio_online": w_on.mean(), "priority_mean": prio.mean(),
            "online_frac": batch["online_rows"].mean()}
    return new, prio, info


def _vmapped_step(tx: optax.GradientTransformation, state: TrainState, grads: Params) -> tuple[Params, Any]:
    """Each member's own optimiser step (Adam is per parameter, so one over the stacked params is N of them;
    vmapped so a transformation with per-tree statistics would stay per member too)."""
    def one(params, opt_state, g):
        updates, opt_state = tx.update(g, opt_state, params)
        return optax.apply_updates(params, updates), opt_state

    return jax.vmap(one)(state.params, state.opt_state, grads)


_MEMBER_FIELDS = ("actor", "critic", "target_critic", "temperature", "cql_multiplier")


def _prepare(agent: Off2OnAgent, batch: dict[str, Any]) -> Batch:
    """float32 device arrays, shapes checked: pre-training [utd, N·B, ...] → [utd, N, B, ...]; fine-tuning
    [utd, B, ...] with the ratio batch [utd, ratio_batch_size, ...] and online_rows [utd, B]."""
    config, u = agent.config, agent.config.utd
    if not agent.finetuning:
        rows = pretraining_batch_size(config)
        b = {k: jnp.asarray(batch[k], jnp.float32) for k in BATCH_KEYS}
        for k, v in b.items():
            if v.shape[:2] != (u, rows):
                raise ValueError(f"update: batch[{k!r}] has shape {v.shape}, expected [{u}, {rows}, ...] "
                                 f"(num_agents · batch_size rows)")
        b = {k: v.reshape(u, config.num_agents, config.batch_size, *v.shape[2:]) for k, v in b.items()}
        b["mc_returns"] = jnp.full(b["rewards"].shape, -jnp.inf, jnp.float32)  # plain CQL: no bound binds
        return b
    b = kit.prepare_batch(batch, agent, BATCH_KEYS)
    for k in RATIO_KEYS:
        b[k] = jnp.asarray(batch[k], jnp.float32)
        if b[k].shape[:2] != (u, config.ratio_batch_size):
            raise ValueError(f"update: batch[{k!r}] has shape {b[k].shape}, expected [{u}, "
                             f"{config.ratio_batch_size}, ...]")
    b["online_rows"] = jnp.asarray(batch["online_rows"], jnp.float32)
    return b


@functools.partial(jax.jit, donate_argnums=0)
def update(agent: Off2OnAgent, batch: dict[str, Any]) -> tuple[Off2OnAgent, dict[str, jax.Array]]:
    """U gradient steps (lax.scan over the leading axis of `batch`) of the phase the agent is in. The agent is
    donated."""
    config = agent.config
    batch = _prepare(agent, batch)
    rng, key = jax.random.split(agent.rng)
    keys = jax.random.split(key, config.utd)

    if not agent.finetuning:
        def body(carry, xs):
            members, step = carry
            minibatch, k = xs
            members, info = pretrain_step(config, agent.act_dim, members, minibatch, k, step)
            return (members, step + 1), info

        members = {name: getattr(agent, name) for name in _MEMBER_FIELDS}
        (members, _), infos = jax.lax.scan(body, (members, agent.critic_step), (batch, keys))
        new = agent.replace(**members)
    else:
        def body(carry, xs):
            minibatch, k = xs
            nets, prio, info = finetune_step(config, agent.act_dim, carry, minibatch, k)
            return {**carry, **nets}, (prio, info)

        nets = {name: getattr(agent, name) for name in ("actor", "critic", "target_critic", "temperature", "ratio")}
        nets, (prio, infos) = jax.lax.scan(body, nets, (batch, keys))
        new = agent.replace(**nets, priorities=prio)
    new = new.replace(rng=rng, step=agent.step + 1, critic_step=agent.critic_step + config.utd)
    # every TRAIN_METRICS column in both phases: the other phase's are NaN (empty in train.csv's reading)
    metrics = {name: jnp.full((), jnp.nan, jnp.float32) for name in TRAIN_METRICS} | kit.scan_metrics(infos)
    return new, kit.float32_metrics(metrics)


# ---------------------------------------------------------------------------------------------------------
# Acting: the ensemble policy tanh N(μ̄, σ̄²) to explore, tanh(μ̄) to evaluate (official
# ParallelTanhGaussianPolicy and MakeDeterministic), in both phases
# ---------------------------------------------------------------------------------------------------------

acting = Acting(ensemble_policy, draw=lambda key, mean, log_std: sample_tanh_normal(key, mean, log_std)[0],
                mode=jnp.tanh)
sample_actions, eval_actions = acting.sample_actions, acting.eval_actions


__all__ = ["RATIO_KEYS", "TRAIN_METRICS", "EnsemblePolicy", "Off2OnAgent", "RatioNet", "acting", "create_agent",
           "cql_actor_step", "ensemble_moments", "eval_actions", "finetune_step", "log_alpha_loss",
           "member_config", "new_priorities", "pretrain_step", "pretraining_batch_size", "priorities",
           "ratio_loss", "sample_actions", "update", "warm_start"]
