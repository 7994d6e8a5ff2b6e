"""The RLPD update against its previous formulation, same process, interleaved: seconds per env step and ratio.

    python -m benchmarks.speed.update_ab                       # quickstart and paper (locomotion) size
    python -m benchmarks.speed.update_ab --sizes quickstart --rounds 15 --calls 5
    python -m benchmarks.speed.update_ab --json                # last line: one JSON object
    python -m benchmarks.speed.update_ab --peeled --sizes quickstart   # the last critic step beside the actor step
    python -m benchmarks.speed.update_ab --unroll 10 --sizes quickstart  # the critic steps' scan unrolled

"old" is `rlpd_cli.agents.sac.update` as it is. "new" is `hoisted_update` below, a candidate with the same math:
every critic step's random draws (the noise ε of ã', the target subset Z, the dropout keys) drawn for all U steps
at once, vmapped, before the `lax.scan`, instead of inside each step, where XLA:CPU runs the random-number
generator's rolled threefry loop (5 rounds) several times per critic step; `--subset-only` hoists only Z's draw
(a shuffle: two such loops and a sort), leaving ε to be drawn inside. `--peeled` times `peeled_update` instead:
the last critic step taken out of the scan and run in one piece with the actor and temperature step after it
(`sac.critic_step` and `sac.actor_step` themselves, the same keys). `--unroll K` times `unrolled_update(K)`:
`sac.update` with its scan unrolled K steps per loop iteration (K = UTD: no loop at all). The candidates are built from `sac`'s own
pieces (`actor_step`, `td_target`, `sample_critic_subset`, the networks). Both start from the same agent and
batches; the script first checks that they give the same parameters and metrics over a few updates (float32
rounding), then times them in alternating rounds (old, new, new, old, ...) so that load from other processes
hits both alike, and prints the median wall and process-CPU seconds of each, the ratios, the CPU model and the
load average. On a loaded machine read both: wall time there is mostly waiting for a core, and CPU time counts
XLA's worker threads spinning.

Sizes: quickstart = suites/quickstart.yaml's agent (E 10, Z 1, 2 × 64 LayerNorm, batch 96, UTD 10, PointMaze
obs 8 / act 2); locomotion / antmaze = the paper's (E 10, 2 or 3 × 256, batch 256, UTD 20); tiny = the test's.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from benchmarks.speed import xla_env  # first: sets XLA_FLAGS before JAX's backend starts
from rlpd_cli.agents import create_agent, encoders, kit, sac
from rlpd_cli.agents.config import AgentConfig
from rlpd_cli.agents.networks import sample_tanh_normal
from tests.agent_util import make_batch

# (obs_dim, act_dim, AgentConfig overrides)
SIZES: dict[str, tuple[int, int, dict]] = {
    "quickstart": (8, 2, dict(hidden_dim=64, num_layers=2, ensemble_size=10, num_min_qs=1, backup_entropy=False,
                              utd=10, init_temperature=0.1, batch_size=96)),
    "locomotion": (17, 6, dict(ensemble_size=10, num_min_qs=2, num_layers=2, backup_entropy=True)),
    "antmaze": (29, 8, dict(ensemble_size=10, num_min_qs=1, num_layers=3, backup_entropy=False)),
    "tiny": (8, 2, dict(hidden_dim=16, ensemble_size=2, num_min_qs=1, utd=2, batch_size=16)),  # the test's
}


def _draws(config: AgentConfig, act_dim: int, subset_only: bool, key: jax.Array) -> dict[str, jax.Array]:
    """One critic step's draws from its key, split as sac.critic_step splits it."""
    k_pi, k_subset, k_drop_target, k_drop = jax.random.split(key, 4)
    draws = {"subset": sac.sample_critic_subset(k_subset, config.ensemble_size, config.num_min_qs),
             "drop_target": k_drop_target, "drop": k_drop}
    if subset_only:
        return {**draws, "pi": k_pi}
    return {**draws, "noise": jax.random.normal(k_pi, (config.batch_size, act_dim), jnp.float32)}


def _tanh_normal(draws: dict[str, jax.Array], mean: jax.Array, log_std: jax.Array) -> tuple[jax.Array, jax.Array]:
    """networks.sample_tanh_normal, with its ε given when it was drawn beforehand."""
    if "pi" in draws:
        return sample_tanh_normal(draws["pi"], mean, log_std)
    eps = draws["noise"]
    u = mean + jnp.exp(log_std) * eps
    log_normal = -0.5 * eps**2 - log_std - 0.5 * jnp.log(2.0 * jnp.pi)
    log_det = 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))
    return jnp.tanh(u), jnp.sum(log_normal - log_det, axis=-1)


def _critic_step(nets, config, critic, target, actor_params, alpha, batch, draws):
    """sac.critic_step with the step's draws given (state agents, no pixels)."""
    training = config.critic_dropout > 0
    mean, log_std = nets.actor.apply({"params": actor_params}, batch["next_observations"])
    next_actions, next_log_probs = _tanh_normal(draws, mean, log_std)
    subset_params = encoders.gather_members(target.params, draws["subset"])
    next_qs = nets.target_subset.apply({"params": subset_params}, batch["next_observations"], next_actions,
                                       training, rngs={"dropout": draws["drop_target"]})
    y = jax.lax.stop_gradient(sac.td_target(batch["rewards"], batch["masks"], next_qs, next_log_probs,
                                            config.discount, alpha, config.backup_entropy))

    def loss_fn(params):
        qs = nets.critic.apply({"params": params}, batch["observations"], batch["actions"], training,
                               rngs={"dropout": draws["drop"]})
        return jnp.mean((qs - y[None]) ** 2), qs

    (loss, qs), grads = jax.value_and_grad(loss_fn, has_aux=True)(critic.params)
    updates, opt_state = nets.critic_tx.update(grads, critic.opt_state, critic.params)
    params = optax.apply_updates(critic.params, updates)
    target = target.replace(params=optax.incremental_update(params, target.params, config.tau))
    info = {"critic_loss": loss, "q_mean": qs.mean(), "q_max": qs.max(), "target_q_mean": y.mean(),
            **sac._half_stats(config, qs)}
    return kit.TrainState(params, opt_state), target, info


def _update_start(agent, batch):
    """What `sac.update` does before its critic steps (state agents): config, networks, batch, keys, α."""
    config = agent.config
    nets = sac.networks(config, agent.act_dim)
    return (config, nets, kit.prepare_batch(batch, agent), sac.update_keys(agent.rng, config.utd),
            nets.temperature.apply({"params": agent.temperature.params}))


def _actor_step_and_agent(nets, agent, critic, target, infos, last, actor_key, rng):
    """What `sac.update` does after its critic steps: the actor and temperature step on the last minibatch, the
    metrics, the next agent."""
    config = agent.config
    actor, temperature, actor_info = sac.actor_step(nets, config, agent.actor, agent.temperature, critic.params,
                                                    last, actor_key)
    metrics = {**kit.scan_metrics(infos), **actor_info}
    new_agent = agent.replace(actor=actor, critic=critic, target_critic=target, temperature=temperature, rng=rng,
                              step=agent.step + 1, critic_step=agent.critic_step + config.utd)
    return new_agent, kit.float32_metrics(metrics)


def hoisted_update(subset_only: bool):
    """`sac.update` (state agents) with its critic steps' draws made before the scan."""
    @functools.partial(jax.jit, donate_argnums=0)
    def update(agent: sac.Agent, batch: kit.Batch) -> tuple[sac.Agent, dict[str, jax.Array]]:
        config, nets, batch, (rng, step_keys, actor_key), alpha = _update_start(agent, batch)
        draws = jax.vmap(functools.partial(_draws, config, agent.act_dim, subset_only))(step_keys)

        def body(carry, xs):
            critic, target = carry
            minibatch, step_draws = xs
            critic, target, info = _critic_step(nets, config, critic, target, agent.actor.params, alpha, minibatch,
                                                step_draws)
            return (critic, target), info

        (critic, target), infos = jax.lax.scan(body, (agent.critic, agent.target_critic), (batch, draws))
        return _actor_step_and_agent(nets, agent, critic, target, infos, jax.tree.map(lambda x: x[-1], batch),
                                     actor_key, rng)

    return update


def peeled_update():
    """`sac.update` (state agents) with its last critic step out of the `lax.scan`, in one straight-line piece
    with the actor and temperature step that follows it, so that XLA can schedule and fuse the two together:
    the same steps, keys and order."""
    @functools.partial(jax.jit, donate_argnums=0)
    def update(agent: sac.Agent, batch: kit.Batch) -> tuple[sac.Agent, dict[str, jax.Array]]:
        config, nets, batch, (rng, step_keys, actor_key), alpha = _update_start(agent, batch)

        def step(critic, target, minibatch, key):
            return sac.critic_step(nets, config, critic, target, agent.actor.params, alpha, minibatch, key)

        def body(carry, xs):
            critic, target, info = step(*carry, *xs)
            return (critic, target), info

        first = jax.tree.map(lambda x: x[:-1], (batch, step_keys))
        (critic, target), infos = jax.lax.scan(body, (agent.critic, agent.target_critic), first)
        last = jax.tree.map(lambda x: x[-1], batch)
        critic, target, info = step(critic, target, last, step_keys[-1])
        infos = jax.tree.map(lambda xs, x: jnp.concatenate([xs, x[None]]), infos, info)
        return _actor_step_and_agent(nets, agent, critic, target, infos, last, actor_key, rng)

    return update


def unrolled_update(unroll: int):
    """`sac.update` (state agents) with its critic steps' `lax.scan` unrolled `unroll` steps per iteration, so
    that XLA sees (and may fuse across) consecutive steps: the same steps and keys."""
    @functools.partial(jax.jit, donate_argnums=0)
    def update(agent: sac.Agent, batch: kit.Batch) -> tuple[sac.Agent, dict[str, jax.Array]]:
        config, nets, batch, (rng, step_keys, actor_key), alpha = _update_start(agent, batch)

        def body(carry, xs):
            critic, target = carry
            minibatch, key = xs
            critic, target, info = sac.critic_step(nets, config, critic, target, agent.actor.params, alpha,
                                                   minibatch, key)
            return (critic, target), info

        (critic, target), infos = jax.lax.scan(body, (agent.critic, agent.target_critic), (batch, step_keys),
                                               unroll=unroll)
        return _actor_step_and_agent(nets, agent, critic, target, infos, jax.tree.map(lambda x: x[-1], batch),
                                     actor_key, rng)

    return update


UPDATES: dict = {"old": sac.update, "new": hoisted_update(subset_only=False)}


def max_differences(size: str, updates: int = 3) -> dict[str, float]:
    """Largest |old − new| over every parameter / optimiser leaf and over the metrics after `updates` updates
    from the same agent and batches, and the largest |value| for scale."""
    obs_dim, act_dim, overrides = SIZES[size]
    config = AgentConfig(**overrides)
    batches = [make_batch(config, obs_dim, act_dim, seed=i, terminal_every=7) for i in range(updates)]
    out = {}
    for name, fn in UPDATES.items():
        agent, metrics = create_agent(config, obs_dim, act_dim, seed=3), []
        for batch in batches:
            agent, m = fn(agent, batch)
            metrics.append(m)
        out[name] = (agent, metrics)
    (a, ma), (b, mb) = out["old"], out["new"]
    leaves_a, leaves_b = jax.tree.leaves(a), jax.tree.leaves(b)
    params = max(float(np.max(np.abs(np.asarray(x, np.float64) - np.asarray(y, np.float64))))
                 for x, y in zip(leaves_a, leaves_b, strict=True))
    metric = max(abs(float(x[k]) - float(y[k])) for x, y in zip(ma, mb, strict=True) for k in x)
    scale = max(float(np.max(np.abs(np.asarray(x)))) for x in leaves_a if np.asarray(x).dtype == np.float32)
    return {"max_abs_param_diff": params, "max_abs_metric_diff": metric, "max_abs_param": scale,
            "metric_keys_equal": all(set(x) == set(y) for x, y in zip(ma, mb, strict=True))}


def time_size(size: str, rounds: int, calls: int) -> dict:
    obs_dim, act_dim, overrides = SIZES[size]
    config = AgentConfig(**overrides)
    batch = make_batch(config, obs_dim, act_dim, seed=0, terminal_every=100)
    state = {name: create_agent(config, obs_dim, act_dim, seed=0) for name in UPDATES}
    compile_s = {}
    for name, fn in UPDATES.items():
        t0 = time.perf_counter()
        state[name], m = fn(state[name], batch)
        jax.block_until_ready(m)
        compile_s[name] = round(time.perf_counter() - t0, 2)
    times: dict[str, list[float]] = {name: [] for name in UPDATES}
    cpu: dict[str, list[float]] = {name: [] for name in UPDATES}
    load_before = os.getloadavg()[0]
    for r in range(rounds):
        order = list(UPDATES) if r % 2 == 0 else list(reversed(UPDATES))
        for name in order:
            agent, fn = state[name], UPDATES[name]
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(calls):
                agent, m = fn(agent, batch)
            jax.block_until_ready(m)
            times[name].append((time.perf_counter() - t0) / calls)
            cpu[name].append((time.process_time() - c0) / calls)
            state[name] = agent
    old, new = statistics.median(times["old"]), statistics.median(times["new"])
    old_cpu, new_cpu = statistics.median(cpu["old"]), statistics.median(cpu["new"])
    per_round = [o / n for o, n in zip(times["old"], times["new"], strict=True)]
    return {"size": size, "old_s_per_env_step": round(old, 5), "new_s_per_env_step": round(new, 5),
            "speedup_old_over_new": round(old / new, 3), "median_per_round_speedup": round(statistics.median(per_round), 3),
            "old_cpu_s_per_env_step": round(old_cpu, 5), "new_cpu_s_per_env_step": round(new_cpu, 5),
            "cpu_speedup_old_over_new": round(old_cpu / new_cpu, 3),
            "rounds": rounds, "calls_per_round": calls, "compile_s": compile_s,
            "load_avg_1m": [round(load_before, 2), round(os.getloadavg()[0], 2)]}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", choices=sorted(SIZES), default=["quickstart", "locomotion"])
    parser.add_argument("--rounds", type=int, default=10, help="alternating rounds (each: old then new, or reversed)")
    parser.add_argument("--calls", type=int, default=0, help="updates per round (default: 10 quickstart, 2 paper size)")
    parser.add_argument("--subset-only", action="store_true", help="hoist only the target subset's draw")
    parser.add_argument("--peeled", action="store_true",
                        help="candidate: the last critic step out of the scan, beside the actor and temperature step")
    parser.add_argument("--unroll", type=int, default=0,
                        help="candidate: the critic steps' scan unrolled this many steps per iteration (UTD: fully)")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    parser.add_argument("--xla-flags", default=None, help="XLA_FLAGS for this run (default: the learner's CPU flags)")
    args = parser.parse_args(argv)
    if args.peeled + bool(args.unroll) + args.subset_only > 1:
        parser.error("--peeled, --unroll and --subset-only are separate candidates: give one")
    if args.unroll < 0:
        parser.error("--unroll: give a positive number of steps")
    if args.unroll:
        UPDATES["new"], candidate = unrolled_update(args.unroll), f"scan unrolled {args.unroll}"
    elif args.peeled:
        UPDATES["new"], candidate = peeled_update(), "peeled last critic step"
    else:
        UPDATES["new"] = hoisted_update(subset_only=args.subset_only)
        candidate = "hoisted subset draw" if args.subset_only else "hoisted draws"
    result = {"candidate": candidate, **xla_env.machine_record(), "sizes": []}
    for size in args.sizes:
        calls = args.calls or (10 if size == "quickstart" else 2)
        row = {**time_size(size, args.rounds, calls), **max_differences(size)}
        result["sizes"].append(row)
        if not args.json:
            print(f"{size:<11} wall old {row['old_s_per_env_step']:.4f} s/env step, new {row['new_s_per_env_step']:.4f},"
                  f" old/new {row['speedup_old_over_new']:.2f}× (per-round median {row['median_per_round_speedup']:.2f}×);"
                  f" CPU old {row['old_cpu_s_per_env_step']:.4f}, new {row['new_cpu_s_per_env_step']:.4f},"
                  f" old/new {row['cpu_speedup_old_over_new']:.2f}×;"
                  f"   max |Δparam| {row['max_abs_param_diff']:.1e} (|param| ≤ {row['max_abs_param']:.1f}),"
                  f" max |Δmetric| {row['max_abs_metric_diff']:.1e}   load {row['load_avg_1m']}", flush=True)
    if not args.json:
        print(f"machine: {result['cpu']} ({result['cpus']} CPUs), jax {result['jax']}, XLA_FLAGS {result['xla_flags']}")
    else:
        print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
