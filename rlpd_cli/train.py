"""The online loop: act, step, store, update (UTD), evaluate, log, checkpoint, resume.

This is where the runner (RunSpec, run directory) meets the learner (agents) and the task (envs, data).
Algorithm 1 of the paper, with the batch composition decided by the sampler:

    for t = 1..T:  a ~ π(s) (uniform before start_training);  store (s, a, r̃, mask, s') in R
                   if t > start_training:  one jitted update = UTD critic steps + actor + temperature,
                                           on batches of round(ratio·N) offline and the rest online rows

Algorithms that pre-train (IQL + fine-tuning) first take budget.pretrain_steps gradient steps on the offline
data alone (their replay buffer holds nothing else yet), logged at steps −pretrain_steps … −1, then the
online loop starts at step 0. Offline-only algorithms (BC) never step the env: each loop step is a gradient
step on the offline data, and evaluation is their only env contact.
"""

from __future__ import annotations

import json
import math
import os
import resource
import shutil
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rlpd_cli.errors import Diverged
from rlpd_cli.results import RunDir
from rlpd_cli.specs import RunSpec

STATUS_EVERY_S = 1.0

# Ctrl-C / SIGTERM only set this flag; the loop stops at the top of an iteration. Raising from the signal
# handler could land inside `agents.update`, after the agent's buffers were donated and before the new agent
# was returned, leaving nothing valid to checkpoint (seen under load in the Ctrl-C test).
_stop_requested = threading.Event()


def request_stop(signum: int | None = None, frame: object = None) -> None:
    """Signal handler: finish the current env step, checkpoint, then raise KeyboardInterrupt."""
    _stop_requested.set()


@dataclass
class LoopState:
    step: int = 0
    episodes: int = 0
    pretrain_step: int = 0  # gradient steps of the offline pre-training phase done
    wall_time_s: float = 0.0  # accumulated over resumes
    last_score: float | None = None


def run(spec: RunSpec, run_dir: RunDir) -> LoopState:
    """Train one run to completion (or resume it). Raises Diverged / KeyboardInterrupt / any error."""
    import jax

    from rlpd_cli import agents
    from rlpd_cli.data import MixedSampler, ReplayBuffer
    from rlpd_cli.envs.registry import get_task

    cfg, budget = spec.agent, spec.budget
    task = get_task(spec.task)
    offline = None
    if cfg.uses_offline_data:
        task.ensure_dataset()
        offline = task.load_dataset()
    env = task.make_env(spec.seed)
    obs_dim, act_dim = task.obs_dim, task.act_dim

    reward_factor = 1.0
    if cfg.reward_return_scale and offline is not None:
        reward_factor = return_range_factor(offline.episode_returns())
        offline = offline.with_reward_scale(reward_factor)
    pre_total = budget.pretrain_steps if cfg.pretrains else 0
    online_capacity = 0 if cfg.offline_only else budget.steps
    # IQL fine-tuning acts with its pre-trained policy and updates from the first env step (official recipe).
    warmup = 0 if cfg.pretrains or cfg.offline_only else budget.start_training
    capacity = online_capacity + (offline.size if offline is not None and cfg.buffer == "initialize" else 0)
    buffer = ReplayBuffer(obs_dim, act_dim, capacity)
    agent = agents.create_agent(cfg, obs_dim, act_dim, spec.seed)
    rng = np.random.default_rng(spec.seed)
    state = LoopState()

    ckpt = Checkpoint(run_dir.checkpoint_dir)
    if ckpt.exists():
        agent, buffer, rng, state = ckpt.load(agent, buffer)
        logged = state.step if state.pretrain_step >= pre_total else state.pretrain_step - pre_total
        run_dir.eval_log().truncate_after(logged)
        run_dir.train_log().truncate_after(logged)
    elif cfg.buffer == "initialize" and offline is not None:
        buffer.extend(offline)  # SACfD: offline data lives in the replay buffer, sampled uniformly

    sampler = MixedSampler(buffer, offline if cfg.buffer == "symmetric" else None,
                           cfg.batch_size, cfg.offline_batch_size)
    eval_log, train_log = run_dir.eval_log(), run_dir.train_log()

    def evaluate(step: int) -> None:
        result = task.evaluate(lambda o: agents.eval_actions(agent, o), budget.eval_episodes,
                               seed=10_000 + spec.seed)
        state.last_score = float(result["normalized_score"])
        eval_log.append({"step": step, **result, "wall_time_s": wall_before + elapsed(),
                         "env_steps_per_s": speed.rate()})
        if not math.isfinite(state.last_score):
            state.last_score = None

    started = time.perf_counter()
    wall_before = state.wall_time_s

    def elapsed() -> float:
        return time.perf_counter() - started

    speed = Rate()

    def pretrain(state: LoopState, total: int) -> None:
        """Gradient steps on the replay buffer while it holds the offline data only; logged at step − total."""
        nonlocal agent
        every = budget.pretrain_eval_every or budget.eval_every
        if state.pretrain_step == 0:
            evaluate(-total)
        last = 0.0
        try:
            while state.pretrain_step < total:
                if _stop_requested.is_set():
                    raise KeyboardInterrupt("stop requested")
                state.pretrain_step += 1
                logged = state.pretrain_step - total
                agent, metrics = agents.update(agent, sampler.sample(rng, cfg.utd))
                check_finite(metrics, logged)
                speed.tick()
                if state.pretrain_step % budget.log_every == 0:
                    train_log.append({"step": logged, **{k: float(v) for k, v in metrics.items()},
                                      "steps_per_s": speed.rate(), "wall_time_s": wall_before + elapsed(),
                                      "peak_rss_mb": peak_rss_mb()})
                if state.pretrain_step % every == 0 and logged < 0:  # step 0 is the online phase's first eval
                    state.wall_time_s = wall_before + elapsed()
                    evaluate(logged)
                if state.pretrain_step % budget.checkpoint_every == 0 and logged < 0:
                    state.wall_time_s = wall_before + elapsed()
                    ckpt.save(agent, buffer, rng, state)
                now = time.perf_counter()
                if now - last > STATUS_EVERY_S:
                    last = now
                    run_dir.update_status(step=logged, total_steps=budget.steps, phase="pretrain",
                                          steps_per_s=speed.rate(), latest_score=state.last_score,
                                          wall_time_s=wall_before + elapsed(), peak_rss_mb=peak_rss_mb())
        except KeyboardInterrupt:
            state.wall_time_s = wall_before + elapsed()
            ckpt.save(agent, buffer, rng, state)
            raise
        speed.times.clear()  # the online rate (env steps/s) starts afresh
        run_dir.update_status(phase="online")

    run_dir.update_status(state="running", step=state.step, total_steps=budget.steps, pid=os.getpid(),
                          started_at=time.time(), run_id=spec.run_id, device=str(jax.devices()[0]))
    if pre_total and state.pretrain_step < pre_total:
        pretrain(state, pre_total)
    if state.step == 0:
        evaluate(0)

    obs, _ = env.reset(seed=spec.seed + 1_000 * state.episodes)
    metrics: dict[str, Any] = {}
    last_status = 0.0
    try:
        while state.step < budget.steps:
            if _stop_requested.is_set():
                raise KeyboardInterrupt("stop requested")
            state.step += 1
            step = state.step
            if not cfg.offline_only:
                if step <= warmup:
                    action = rng.uniform(-1.0, 1.0, size=act_dim).astype(np.float32)
                else:
                    agent, action = agents.sample_actions(agent, obs)
                next_obs, reward, terminated, truncated, _ = env.step(action)
                # Bootstrap through time limits: mask is 0 only on a true termination.
                buffer.insert(obs, action, task.train_reward(np.float32(reward)) * np.float32(reward_factor),
                              0.0 if terminated else 1.0, next_obs)
                obs = next_obs
                if terminated or truncated:
                    state.episodes += 1
                    obs, _ = env.reset(seed=spec.seed + 1_000 * state.episodes)

            if step > warmup:
                agent, metrics = agents.update(agent, sampler.sample(rng, cfg.utd))
                check_finite(metrics, step)
            speed.tick()

            if step % budget.log_every == 0 and metrics:
                train_log.append({"step": step, **{k: float(v) for k, v in metrics.items()},
                                  "steps_per_s": speed.rate(), "wall_time_s": wall_before + elapsed(),
                                  "peak_rss_mb": peak_rss_mb()})
            if step % budget.eval_every == 0 or step == budget.steps:
                state.wall_time_s = wall_before + elapsed()
                evaluate(step)
            if step % budget.checkpoint_every == 0 and step < budget.steps:
                state.wall_time_s = wall_before + elapsed()
                ckpt.save(agent, buffer, rng, state)
            now = time.perf_counter()
            if now - last_status > STATUS_EVERY_S:
                last_status = now
                _status(run_dir, state, budget.steps, speed.rate())
    except KeyboardInterrupt:
        # Ctrl-C / SIGTERM: keep what was learned so the same command resumes from here.
        state.wall_time_s = wall_before + elapsed()
        ckpt.save(agent, buffer, rng, state)
        raise
    state.wall_time_s = wall_before + elapsed()
    _status(run_dir, state, budget.steps, speed.rate())
    ckpt.remove()  # a finished run is never resumed; its CSVs are the record
    return state


def return_range_factor(returns: np.ndarray) -> float:
    """1000 / (max − min episode return): IQL's locomotion reward scale (official train_finetune.py)."""
    spread = float(np.max(returns) - np.min(returns)) if len(returns) else 0.0
    if not math.isfinite(spread) or spread <= 0:
        raise ValueError("reward_return_scale needs dataset episodes with different returns")
    return 1000.0 / spread


def check_finite(metrics: dict[str, Any], step: int) -> None:
    for key in ("critic_loss", "q_max", "actor_loss"):
        if key in metrics and not math.isfinite(float(metrics[key])):
            raise Diverged(step, key)


def _status(run_dir: RunDir, state: LoopState, total: int, rate: float) -> None:
    eta = (total - state.step) / rate if rate > 0 else None
    run_dir.update_status(step=state.step, total_steps=total, steps_per_s=rate, eta_s=eta,
                          latest_score=state.last_score, wall_time_s=state.wall_time_s,
                          peak_rss_mb=peak_rss_mb())


class Rate:
    """Env steps per second over a sliding window (the ETA must follow UTD warm-up, not the random phase)."""

    def __init__(self, window: int = 200):
        self.times: list[float] = []
        self.window = window

    def tick(self) -> None:
        self.times.append(time.perf_counter())
        if len(self.times) > self.window:
            del self.times[: len(self.times) - self.window]

    def rate(self) -> float:
        if len(self.times) < 2:
            return 0.0
        return (len(self.times) - 1) / max(self.times[-1] - self.times[0], 1e-9)


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class Checkpoint:
    """agent.msgpack + buffer.npz + loop.json, written to a sibling dir and renamed (never half-written)."""

    def __init__(self, path: Path):
        self.path = Path(path)

    def exists(self) -> bool:
        return (self.path / "loop.json").exists()

    def save(self, agent: Any, buffer: Any, rng: np.random.Generator, state: LoopState) -> None:
        from rlpd_cli.agents import save_agent

        tmp = self.path.with_name(self.path.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        save_agent(agent, tmp / "agent.msgpack")
        buffer.save(tmp / "buffer.npz")
        (tmp / "loop.json").write_text(json.dumps({
            "step": state.step, "episodes": state.episodes, "pretrain_step": state.pretrain_step,
            "wall_time_s": state.wall_time_s,
            "last_score": state.last_score, "rng": rng.bit_generator.state}))
        old = self.path.with_name(self.path.name + ".old")
        if self.path.exists():
            os.replace(self.path, old)
        os.replace(tmp, self.path)
        shutil.rmtree(old, ignore_errors=True)

    def load(self, agent: Any, buffer: Any) -> tuple[Any, Any, np.random.Generator, LoopState]:
        from rlpd_cli.agents import load_agent

        meta = json.loads((self.path / "loop.json").read_text())
        agent = load_agent(agent, self.path / "agent.msgpack")
        buffer = buffer.load(self.path / "buffer.npz")
        rng = np.random.default_rng()
        rng.bit_generator.state = meta["rng"]
        state = LoopState(step=meta["step"], episodes=meta["episodes"], wall_time_s=meta["wall_time_s"],
                          last_score=meta.get("last_score"), pretrain_step=meta.get("pretrain_step", 0))
        return agent, buffer, rng, state

    def remove(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)
