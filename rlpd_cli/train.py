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

import math
import os
import resource
import threading
import time
from typing import Any

import numpy as np

from rlpd_cli.checkpointing import Checkpoint, LoopState, check_finite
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


def run(spec: RunSpec, run_dir: RunDir) -> LoopState:
    """Train one run to completion (or resume it). Raises Diverged / KeyboardInterrupt / any error."""
    import jax

    from rlpd_cli import agents
    from rlpd_cli.data import MixedSampler
    from rlpd_cli.data.pixels import replay_buffer_for
    from rlpd_cli.tasks.registry import get_task
    from rlpd_cli.tracking import open_sink, warn

    cfg, budget = spec.agent, spec.budget
    task = get_task(spec.task)
    sink = open_sink(spec, run_dir, task)  # trackers + videos (sets MUJOCO_GL before MuJoCo loads)
    offline = None
    if cfg.uses_offline_data:
        offline = task.load_dataset()  # made local before the run starts (worker.py: datagen.ensure_dataset)
    env = task.make_env(spec.seed)
    act_dim = task.act_dim

    reward_factor = 1.0
    if cfg.reward_return_scale and offline is not None:
        reward_factor = return_range_factor(offline.episode_returns())
        offline = offline.with_reward_scale(reward_factor)
    pre_total = budget.pretrain_steps if cfg.pretrains else 0
    online_capacity = 0 if cfg.offline_only else budget.steps
    # IQL fine-tuning acts with its pre-trained policy and updates from the first env step (official recipe).
    warmup = 0 if cfg.pretrains or cfg.offline_only else budget.start_training
    capacity = online_capacity + (offline.size if offline is not None and cfg.buffer == "initialize" else 0)
    # pixel tasks: frames stored once, and the agent gets the (H, W, 3·S) observation shape
    buffer, obs_dim = replay_buffer_for(task, act_dim, capacity, offline if cfg.buffer == "initialize" else None)
    agent = agents.create_agent(cfg, obs_dim, act_dim, spec.seed)
    rng = np.random.default_rng(spec.seed)
    state = LoopState()

    ckpt = Checkpoint(run_dir.checkpoint_dir)
    restored = ckpt.load_latest(agent, buffer, warn=lambda note: warn(run_dir, note))  # worker.log + status
    if restored is not None:
        agent, buffer, rng, state = restored
    elif cfg.buffer == "initialize" and offline is not None:
        buffer.extend(offline)  # SACfD: offline data lives in the replay buffer, sampled uniformly
    # Rows logged after the restored step (or by a start that left no checkpoint) will be produced again;
    # during pre-training the logged step is pretrain_step - pretrain_steps (negative).
    if restored is None:
        logged = -pre_total - 1
    else:
        logged = state.step if state.pretrain_step >= pre_total else state.pretrain_step - pre_total
    run_dir.eval_log().truncate_after(logged)
    run_dir.train_log().truncate_after(logged)

    sampler = MixedSampler(buffer, offline if cfg.buffer == "symmetric" else None,
                           cfg.batch_size, cfg.offline_batch_size)
    eval_log, train_log = run_dir.eval_log(), run_dir.train_log(agents.train_metrics(cfg))

    def evaluate(step: int) -> None:
        result = task.evaluate(lambda o: agents.eval_actions(agent, o), budget.eval_episodes,
                               seed=10_000 + spec.seed)
        state.last_score = float(result["normalized_score"])
        row = {"step": step, **result, "wall_time_s": wall_before + elapsed(), "env_steps_per_s": speed.rate()}
        eval_log.append(row)
        speed.pause(sink.eval(row, lambda o: agents.eval_actions(agent, o)))  # video time stays out of steps/s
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
        if state.pretrain_step == 0 and not eval_log.has_step(-total):  # see the step-0 evaluation below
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
                    row = {"step": logged, **{k: float(v) for k, v in metrics.items()}, "steps_per_s": speed.rate(),
                           "wall_time_s": wall_before + elapsed(), "peak_rss_mb": peak_rss_mb()}
                    train_log.append(row)
                    sink.train(row)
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
    # A stop requested during this first evaluation lands at the top of the loop, before step 1: the
    # checkpoint then holds step 0 and its evaluation is already logged, so a resume must not log it again.
    if state.step == 0 and not eval_log.has_step(0):
        evaluate(0)

    obs, _ = env.reset(seed=spec.seed + 1_000 * state.episodes)
    metrics: dict[str, Any] = {}
    episodes = OnlineEpisodes()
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
                next_obs, reward, terminated, truncated, info = env.step(action)
                episodes.step(float(reward), info)
                # Bootstrap through time limits: mask is 0 only on a true termination.
                buffer.insert(obs, action, task.train_reward(np.float32(reward)) * np.float32(reward_factor),
                              0.0 if terminated else 1.0, next_obs)
                obs = next_obs
                if terminated or truncated:
                    episodes.end()
                    state.episodes += 1
                    obs, _ = env.reset(seed=spec.seed + 1_000 * state.episodes)

            if step > warmup:
                agent, metrics = agents.update(agent, sampler.sample(rng, cfg.utd))
                check_finite(metrics, step)
            speed.tick()

            if step % budget.log_every == 0 and metrics:
                row = {"step": step, **{k: float(v) for k, v in metrics.items()}, **episodes.flush(),
                       "steps_per_s": speed.rate(), "wall_time_s": wall_before + elapsed(), "peak_rss_mb": peak_rss_mb()}
                train_log.append(row)
                sink.train(row)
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
    finally:
        sink.close()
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


def _status(run_dir: RunDir, state: LoopState, total: int, rate: float) -> None:
    eta = (total - state.step) / rate if rate > 0 else None
    run_dir.update_status(step=state.step, total_steps=total, steps_per_s=rate, eta_s=eta,
                          latest_score=state.last_score, wall_time_s=state.wall_time_s,
                          peak_rss_mb=peak_rss_mb())


class OnlineEpisodes:
    """Outcomes of the online (training) episodes finished since the last train.csv row.

    The evaluation sees 10 episodes every eval interval; the online episodes show what the agent does in
    between (issue 10: a solved maze that is lost again shows up here first).
    """

    def __init__(self) -> None:
        self.returns: list[float] = []
        self.successes: list[bool] = []
        self._return, self._success, self._has_success = 0.0, False, False

    def step(self, reward: float, info: dict[str, Any]) -> None:
        self._return += reward
        if "success" in info:
            self._has_success = True
            self._success |= bool(info["success"])

    def end(self) -> None:
        self.returns.append(self._return)
        self.successes.append(self._success)
        self._return, self._success = 0.0, False

    def flush(self) -> dict[str, float]:
        n = len(self.returns)
        row = {"online_episodes": float(n),
               "online_return": float(np.mean(self.returns)) if n else math.nan,
               "online_success": float(np.mean(self.successes)) if n and self._has_success else math.nan}
        self.returns, self.successes = [], []
        return row


class Rate:
    """Env steps per second over a sliding window (the ETA must follow UTD warm-up, not the random phase)."""

    def __init__(self, window: int = 200):
        self.times: list[float] = []
        self.window = window

    def tick(self) -> None:
        self.times.append(time.perf_counter())
        if len(self.times) > self.window:
            del self.times[: len(self.times) - self.window]

    def pause(self, seconds: float) -> None:
        """Leave `seconds` spent on something else (a video) out of the rate."""
        self.times = [t + seconds for t in self.times]

    def rate(self) -> float:
        if len(self.times) < 2:
            return 0.0
        return (len(self.times) - 1) / max(self.times[-1] - self.times[0], 1e-9)


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
