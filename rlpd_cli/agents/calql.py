"""Cal-QL (Nakamoto et al., NeurIPS 2023): CQL on the SAC critic, with the Monte-Carlo lower bound that keeps
the pre-trained Q calibrated, so fine-tuning does not unlearn at its start. `calql_bound: false` is plain CQL
(Kumar et al. 2020). Pre-trained offline for budget.pretrain_steps, then fine-tuned online (train.py).

The critic loss of each of the E (twin by default) critics Q_i, on a minibatch of B transitions:

    L_i = mean_b (Q_i(s, a) − y)²  +  α_cql · mean_b [ τ·logsumexp_j (Q̃_ij / τ) − Q_i(s, a) ]

    y     = r + γ·mask·min_i Q'_i(s', ã')      (ã' ~ π(·|s'); with cql_max_target_backup the max of that over
                                                n samples ã'; − α·log π(ã'|s') only with backup_entropy; the
                                                min over all E critics, or a random Z of them when
                                                num_min_qs < ensemble_size, as sac.py draws them)
    Q̃_ij  over 3n proposals per state, each corrected by its log-density (importance sampling):
            Q_i(s, u_j) − log(0.5^|A|)                                   u_j ~ U[−1, 1]^|A|
            max(Q_i(s, ã_j), V_MC(s)) − log π(ã_j|s)                      ã_j ~ π(·|s)
            max(Q_i(s, ã'_j), V_MC(s)) − log π(ã'_j|s')                   ã'_j ~ π(·|s')

with V_MC(s) the return-to-go of the transition in its dataset episode (data/returns.py); the max(·, V_MC) is
Cal-QL's (only with calql_bound). This is the official code's (github.com/nakamotoo/Cal-QL,
JaxCQL/conservative_sac.py): n = cql_n_actions = 10, τ = cql_temp = 1, the data action's Q not in the
logsumexp when importance sampling, the actions and log-probabilities constants for the critic. With
cql_lagrange, α_cql is multiplied by a learned α' = exp(log α') ∈ [0, 1e6] (log α' starts at 1), trained to
drive the penalty to cql_target_action_gap: critic term α'·α_cql·(penalty − gap), α' loss −mean_i of that.

Online rows carry V_MC = −inf (MixedSampler: an online transition has no dataset episode), so the bound never
binds on them: CQL there. (The official code computes the return-to-go of each online episode when it ends.)

Actor and temperature: sac.py's `actor_step` (the mean over the critics, the log-parameterised α), on the last
minibatch after the U critic steps, as sac.py's `update`. Metrics: cql_penalty (mean over critics of
logsumexp − Q(s, a_data), before α_cql), calibration_frac (of the policy actions' Q values of the rows that
have a V_MC, the fraction below it: where the bound binds, whether or not it is on), cql_alpha (the
weight applied: α'·α_cql with cql_lagrange), v_mc_mean (over the rows that have one).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from rlpd_cli.agents import encoders, kit, sac
from rlpd_cli.agents.config import AgentConfig
from rlpd_cli.agents.kit import Acting, Batch, ObsDim, Params, TrainState
from rlpd_cli.agents.networks import CriticEnsemble, TanhNormalPolicy, Temperature, sample_tanh_normal

BATCH_KEYS = (*kit.BATCH_KEYS, "mc_returns")
TRAIN_METRICS = (*sac.TRAIN_METRICS, "td_loss", "cql_penalty", "calibration_frac", "cql_alpha", "v_mc_mean")
ALPHA_PRIME_MAX = 1e6  # official clip of the Lagrange multiplier
LOG_ALPHA_PRIME_INIT = 1.0  # official Scalar(1.0)


class CalQLAgent(struct.PyTreeNode):
    """sac.Agent's fields and the log Lagrange multiplier of the conservative term (used with cql_lagrange)."""

    actor: TrainState
    critic: TrainState
    target_critic: TrainState  # params only
    temperature: TrainState
    cql_multiplier: TrainState  # log α' (a Temperature module: α' = exp of its one parameter)
    rng: jax.Array
    step: jax.Array  # int32: update calls
    critic_step: jax.Array  # int32: critic gradient steps (= U · step)
    config: AgentConfig = struct.field(pytree_node=False)
    obs_dim: int = struct.field(pytree_node=False)
    act_dim: int = struct.field(pytree_node=False)


# ---------------------------------------------------------------------------------------------------------
# Networks
# ---------------------------------------------------------------------------------------------------------

@functools.cache
def networks(config: AgentConfig, act_dim: int) -> sac.Nets:
    """sac.Nets with a critic of critic_num_layers (the official critic is deeper than the policy), all E
    members in the target (min over all of them), and target entropy −|A| unless the config gives one."""
    actor_hidden = (config.hidden_dim,) * config.num_layers
    critic_hidden = (config.hidden_dim,) * (config.critic_num_layers or config.num_layers)
    critic = CriticEnsemble(critic_hidden, config.critic_layer_norm, config.critic_dropout, config.kernel_init,
                            num=config.ensemble_size)
    # the target's minimum: over all E critics (the official Cal-QL), or over a random subset of Z of them when
    # num_min_qs < ensemble_size (its --use_redq ensemble, WSRL's pre-training: E 10, Z 2)
    subset = critic if config.num_min_qs == config.ensemble_size else critic.clone(num=config.num_min_qs)
    if config.critic_weight_decay > 0:
        mask = functools.partial(sac.weight_decay_mask, which=config.weight_decay_mask)
        critic_tx = optax.adamw(config.critic_lr, weight_decay=config.critic_weight_decay, mask=mask)
    else:
        critic_tx = optax.adam(config.critic_lr)
    return sac.Nets(actor=TanhNormalPolicy(act_dim, actor_hidden, config.kernel_init), critic=critic,
                    target_subset=subset, temperature=Temperature(config.init_temperature),
                    actor_tx=optax.adam(config.actor_lr), critic_tx=critic_tx, temp_tx=optax.adam(config.temp_lr),
                    target_entropy=config.default_target_entropy(act_dim))


@functools.cache
def multiplier(config: AgentConfig) -> tuple[Temperature, optax.GradientTransformation]:
    """The Lagrange multiplier α' (log-parameterised, log α' = 1 at init) and its optimiser (Adam, qf_lr)."""
    return Temperature(math.exp(LOG_ALPHA_PRIME_INIT)), optax.adam(config.critic_lr)


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _init(config: AgentConfig, obs_dim: int, act_dim: int, key: jax.Array) -> dict[str, Any]:
    nets = networks(config, act_dim)
    module, tx = multiplier(config)
    key, k_actor, k_critic, k_temp, k_mult = jax.random.split(key, 5)
    return dict(**kit.actor_critic_states(nets, k_actor, k_critic, obs_dim, act_dim),
                temperature=kit.fresh_state(nets.temperature, nets.temp_tx, k_temp),
                cql_multiplier=kit.fresh_state(module, tx, k_mult),
                rng=key, step=jnp.zeros((), jnp.int32), critic_step=jnp.zeros((), jnp.int32))


def create_agent(config: AgentConfig, obs_dim: ObsDim, act_dim: int, seed: int) -> CalQLAgent:
    """A fresh agent; the same (config, dims, seed) always gives the same parameters."""
    obs_dim = kit.agent_obs_dim(config, obs_dim)
    state = _init(config, obs_dim, act_dim, jax.random.PRNGKey(seed))
    return CalQLAgent(**state, config=config, obs_dim=obs_dim, act_dim=act_dim)


# ---------------------------------------------------------------------------------------------------------
# The math
# ---------------------------------------------------------------------------------------------------------

def calibrate(qs: jax.Array, mc_returns: jax.Array) -> jax.Array:
    """Cal-QL's bound max(Q(s, a), V_MC(s)): qs [..., B] (per critic / sample), mc_returns [B]."""
    return jnp.maximum(qs, mc_returns)


def binding_fraction(q_policy: jax.Array, mc_returns: jax.Array) -> jax.Array:
    """Of the policy actions' Q values q_policy [..., B] on rows with a finite V_MC, the fraction below it
    (where `calibrate` changes the value); 0 when no row has one."""
    has = jnp.isfinite(mc_returns)
    binds = (q_policy < mc_returns) & has
    per_row = q_policy.size // mc_returns.size
    return binds.sum() / jnp.maximum(has.sum() * per_row, 1)


def cql_logsumexp(q_rand: jax.Array, q_cur: jax.Array, q_next: jax.Array, log_pi_cur: jax.Array,
                  log_pi_next: jax.Array, act_dim: int, temp: float = 1.0,
                  mc_returns: jax.Array | None = None) -> jax.Array:
    """τ·logsumexp over the 3n importance-weighted proposals, [E, B].

    q_rand, q_cur, q_next: [E, n, B] Q(s, ·) at n uniform actions, n actions of π(·|s), n of π(·|s');
    log_pi_cur, log_pi_next: [n, B] their log-probabilities under π; the uniform density on [−1, 1]^|A| is
    0.5^|A|. With mc_returns [B], the policy actions' values are first bounded below by V_MC(s) (Cal-QL).
    """
    if mc_returns is not None:
        q_cur, q_next = calibrate(q_cur, mc_returns), calibrate(q_next, mc_returns)
    log_uniform = act_dim * math.log(0.5)
    cat = jnp.concatenate([q_rand - log_uniform, q_next - log_pi_next[None], q_cur - log_pi_cur[None]], axis=1)
    return temp * jax.scipy.special.logsumexp(cat / temp, axis=1)


def _repeat(x: jax.Array, n: int) -> jax.Array:
    """[B, ...] → [n, B, ...] (the same rows for each of n samples)."""
    return jnp.broadcast_to(x[None], (n, *x.shape))


def _row_mean(values: jax.Array, rows: jax.Array) -> jax.Array:
    """Mean of values [E, B] over the rows `rows` [B] (NaN when none)."""
    count = rows.sum() * values.shape[0]
    return jnp.where(count > 0, (values * rows).sum() / jnp.maximum(count, 1), jnp.nan)


def _row_max(values: jax.Array, rows: jax.Array) -> jax.Array:
    return jnp.where(rows.any(), jnp.where(rows[None], values, -jnp.inf).max(), jnp.nan)


def critic_step(nets: sac.Nets, config: AgentConfig, critic: TrainState, target: TrainState,
                multiplier_state: TrainState, actor_params: Params, alpha: jax.Array, batch: Batch,
                key: jax.Array) -> tuple[TrainState, TrainState, TrainState, dict[str, jax.Array]]:
    """One CQL / Cal-QL gradient step on every critic (and on log α' with cql_lagrange), then the Polyak step."""
    n, act_dim = config.cql_n_actions, batch["actions"].shape[-1]
    k_target, k_rand, k_cur, k_next = jax.random.split(key, 4)
    target_params = target.params
    if config.num_min_qs < config.ensemble_size:  # a random subset Z of the target critics (sac.py's draw)
        k_target, k_subset = jax.random.split(k_target)
        members = sac.sample_critic_subset(k_subset, config.ensemble_size, config.num_min_qs)
        target_params = encoders.gather_members(target.params, members)
    obs, actions, next_obs, mc = (batch["observations"], batch["actions"], batch["next_observations"],
                                  batch["mc_returns"])
    bsz = actions.shape[0]

    # policy proposals at s and s' (constants for the critic, as the official per-network gradients make them)
    mean, log_std = nets.actor.apply({"params": actor_params}, obs)
    next_mean, next_log_std = nets.actor.apply({"params": actor_params}, next_obs)
    cur_actions, log_pi_cur = sample_tanh_normal(k_cur, _repeat(mean, n), _repeat(log_std, n))
    next_actions, log_pi_next = sample_tanh_normal(k_next, _repeat(next_mean, n), _repeat(next_log_std, n))
    rand_actions = jax.random.uniform(k_rand, (n, bsz, act_dim), minval=-1.0, maxval=1.0)

    # y = r + γ·mask·min_i Q'_i(s', ã')   (max over n samples ã' with cql_max_target_backup)
    if config.cql_max_target_backup:
        t_actions, t_log_pi = sample_tanh_normal(k_target, _repeat(next_mean, n), _repeat(next_log_std, n))
        t_qs = nets.target_subset.apply({"params": target_params}, _repeat(next_obs, n), t_actions).min(axis=0)
        best = jnp.argmax(t_qs, axis=0)
        next_v = jnp.take_along_axis(t_qs, best[None], axis=0)[0]
        next_log_pi = jnp.take_along_axis(t_log_pi, best[None], axis=0)[0]
    else:
        t_action, next_log_pi = sample_tanh_normal(k_target, next_mean, next_log_std)
        next_v = nets.target_subset.apply({"params": target_params}, next_obs, t_action).min(axis=0)
    if config.backup_entropy:
        next_v = next_v - alpha * next_log_pi
    y = jax.lax.stop_gradient(batch["rewards"] + config.discount * batch["masks"] * next_v)
    proposals = jax.lax.stop_gradient((rand_actions, cur_actions, next_actions, log_pi_cur, log_pi_next))
    rand_actions, cur_actions, next_actions, log_pi_cur, log_pi_next = proposals

    log_mult = multiplier_state.params["log_temperature"]
    alpha_prime = jnp.clip(jnp.exp(log_mult), 0.0, ALPHA_PRIME_MAX)
    weight = config.cql_alpha * (jax.lax.stop_gradient(alpha_prime) if config.cql_lagrange else 1.0)
    gap = config.cql_target_action_gap if config.cql_lagrange else 0.0

    def loss_fn(params: Params) -> tuple[jax.Array, tuple[jax.Array, ...]]:
        def q(o: jax.Array, a: jax.Array) -> jax.Array:
            return nets.critic.apply({"params": params}, o, a)

        q_data = q(obs, actions)  # [E, B]
        obs_n = _repeat(obs, n)
        q_rand, q_cur, q_next = q(obs_n, rand_actions), q(obs_n, cur_actions), q(obs_n, next_actions)  # [E, n, B]
        lse = cql_logsumexp(q_rand, q_cur, q_next, log_pi_cur, log_pi_next, act_dim, config.cql_temp,
                            mc if config.calql_bound else None)
        penalty = (lse - q_data).mean(axis=-1)  # [E]
        td_loss = jnp.mean((q_data - y[None]) ** 2)
        loss = td_loss + jnp.mean(weight * (penalty - gap))
        bound = binding_fraction(jnp.concatenate([q_cur, q_next], axis=1), mc)
        return loss, (q_data, td_loss, penalty, bound)

    (loss, (qs, td_loss, penalty, bound)), grads = jax.value_and_grad(loss_fn, has_aux=True)(critic.params)
    updates, opt_state = nets.critic_tx.update(grads, critic.opt_state, critic.params)
    params = optax.apply_updates(critic.params, updates)
    target = target.replace(params=optax.incremental_update(params, target.params, config.tau))

    if config.cql_lagrange:
        # min over log α' of −α'·α_cql·(penalty − gap), mean over the critics (official: ½(critic 1 + critic 2))
        def multiplier_loss(mult_params: Params) -> jax.Array:
            a = jnp.clip(jnp.exp(mult_params["log_temperature"]), 0.0, ALPHA_PRIME_MAX)
            return -jnp.mean(a * config.cql_alpha * (jax.lax.stop_gradient(penalty) - gap))

        _, tx = multiplier(config)
        m_grads = jax.grad(multiplier_loss)(multiplier_state.params)
        m_updates, m_opt = tx.update(m_grads, multiplier_state.opt_state, multiplier_state.params)
        multiplier_state = TrainState(optax.apply_updates(multiplier_state.params, m_updates), m_opt)

    has_mc = jnp.isfinite(mc)
    online = ~has_mc
    info = {"critic_loss": loss, "td_loss": td_loss, "q_mean": qs.mean(), "q_max": qs.max(), "target_q_mean": y.mean(),
            "cql_penalty": penalty.mean(), "calibration_frac": bound, "cql_alpha": weight * jnp.ones(()),
            "v_mc_mean": jnp.where(has_mc.any(), jnp.where(has_mc, mc, 0.0).sum() / jnp.maximum(has_mc.sum(), 1),
                                   jnp.nan),
            "q_mean_online": _row_mean(qs, online), "q_max_online": _row_max(qs, online),
            "q_mean_offline": _row_mean(qs, has_mc), "q_max_offline": _row_max(qs, has_mc)}
    return TrainState(params, opt_state), target, multiplier_state, info


@functools.partial(jax.jit, donate_argnums=0)
def update(agent: CalQLAgent, batch: Batch) -> tuple[CalQLAgent, dict[str, jax.Array]]:
    """One env step (or pre-training step) of training: U critic steps (lax.scan over the leading axis of
    `batch`, [utd, batch_size, ...] with BATCH_KEYS: the five of rlpd_cli.batch and mc_returns, −inf where a
    row has none; a batch without it is all such rows), then sac.py's actor and temperature step on the last
    minibatch. The agent is donated."""
    config = agent.config
    nets = networks(config, agent.act_dim)
    if "mc_returns" not in batch:  # a batch of rlpd_cli.batch's five keys: no row has a V_MC (plain CQL)
        batch = {**batch, "mc_returns": jnp.full(jnp.shape(batch["rewards"]), -jnp.inf, jnp.float32)}
    batch = kit.prepare_batch(batch, agent, BATCH_KEYS)
    rng, step_keys, actor_key = sac.update_keys(agent.rng, config.utd)
    alpha = nets.temperature.apply({"params": agent.temperature.params})

    def body(carry, xs):
        critic, target, mult = carry
        minibatch, key = xs
        critic, target, mult, info = critic_step(nets, config, critic, target, mult, agent.actor.params, alpha,
                                                 minibatch, key)
        return (critic, target, mult), info

    (critic, target, mult), infos = jax.lax.scan(body, (agent.critic, agent.target_critic, agent.cql_multiplier),
                                                 (batch, step_keys))
    last = jax.tree.map(lambda x: x[-1], batch)
    actor, temperature, actor_info = sac.actor_step(nets, config, agent.actor, agent.temperature, critic.params,
                                                    last, actor_key)
    # q_max* over the steps: the largest (NaN-free where the rows exist); everything else the mean
    metrics = {**kit.scan_metrics(infos), **actor_info}
    new_agent = agent.replace(actor=actor, critic=critic, target_critic=target, temperature=temperature,
                              cql_multiplier=mult, rng=rng, step=agent.step + 1,
                              critic_step=agent.critic_step + config.utd)
    return new_agent, kit.float32_metrics(metrics)


# ---------------------------------------------------------------------------------------------------------
# Acting: sac.py's (a ~ tanh(N(μ, σ²)) to explore, tanh(μ) to evaluate)
# ---------------------------------------------------------------------------------------------------------

acting = Acting(lambda config, act_dim: networks(config, act_dim).actor,
                draw=lambda key, mean, log_std: sample_tanh_normal(key, mean, log_std)[0], mode=jnp.tanh)
sample_actions, eval_actions = acting.sample_actions, acting.eval_actions


__all__ = ["BATCH_KEYS", "TRAIN_METRICS", "CalQLAgent", "acting", "binding_fraction", "calibrate", "create_agent",
           "critic_step", "cql_logsumexp", "eval_actions", "multiplier", "networks", "sample_actions", "update"]
