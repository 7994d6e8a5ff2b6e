"""The one rollout engine: envs stepped in lockstep, the policy called once per step on the live episodes.

Evaluation (`Task.evaluate`), dataset generation (`datagen/`: locomotion, pixel and maze data) and the
behaviour policies' evaluation (`datagen/behaviour.py`) all run their episodes here. Episode k of a rollout
with seed s resets with seed `s * 1_000_003 + k` and draws its own noise (and reset options) from
`default_rng([s, k])`, whichever env slot runs it, so a rollout is a function of (seed, k) alone, not of how
many envs run side by side. A slot that finishes its episode starts the next pending one; the policy only
sees the live episodes.

Exactly one of `episodes` / `transitions` bounds a rollout; with `transitions` the last episode is cut at the
budget and marked truncated.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

RESET_SEED_STRIDE = 1_000_003


class Episode:
    """One episode of a rollout: its index k, reset seed and noise, what it returned, and (when recorded)
    its steps: observations [T+1], actions, rewards, terminations, truncations [T], successes [T+1]."""

    def __init__(self, k: int, seed: int, obs: Any, info: dict, rng: np.random.Generator, record: bool):
        self.k, self.seed, self.rng, self.obs = k, seed, rng, obs
        self.length, self.ret = 0, 0.0
        self.success, self.has_success = False, False  # info['success'] at any step; reported at all
        self.dense = math.nan  # info['dense_reward'] summed (binary Adroit), NaN where absent
        self.record = record
        if record:
            self.observations, self.actions, self.rewards = [obs], [], []
            self.terminations, self.truncations = [], []
            self.successes = [bool(info.get("success", False))]

    def step(self, action: np.ndarray, obs: Any, reward: float, terminated: bool, truncated: bool,
             info: dict) -> None:
        self.obs = obs
        self.length += 1
        self.ret += float(reward)
        if "success" in info:
            self.has_success = True
            self.success |= bool(info["success"])
        if "dense_reward" in info:
            self.dense = (0.0 if math.isnan(self.dense) else self.dense) + float(info["dense_reward"])
        if self.record:
            self.observations.append(obs)
            self.actions.append(action)
            self.rewards.append(float(reward))
            self.terminations.append(bool(terminated))
            self.truncations.append(bool(truncated))
            self.successes.append(bool(info.get("success", False)))

    def cut(self, steps: int) -> None:
        """Keep the first `steps` steps, the last one marked truncated (a time-limit-style cut, not a terminal)."""
        self.observations, self.successes = self.observations[: steps + 1], self.successes[: steps + 1]
        self.actions, self.rewards = self.actions[:steps], self.rewards[:steps]
        self.terminations, self.truncations = self.terminations[:steps], self.truncations[:steps]
        self.truncations[-1] = True
        self.length = steps


Policy = Callable[[list[Episode]], np.ndarray]  # the live episodes (their .obs, .rng) -> actions [n, a]


def stacked_obs(live: list[Episode]) -> np.ndarray:
    """The live episodes' current observations as one float32 batch [n, ...]."""
    return np.stack([ep.obs for ep in live]).astype(np.float32)


def rollout(envs: list, policy: Policy, *, seed: int, episodes: int | None = None,
            transitions: int | None = None, record: bool = True,
            reset_options: Callable[[np.random.Generator], dict] | None = None,
            progress: Callable[[int, int], None] | None = None) -> list[Episode]:
    """Run episodes on `envs` (reused, never closed here; at most len(envs) at a time); returns them by k.

    `reset_options(rng)` draws an episode's reset options from its own generator before its first action.
    `progress(done, total)` is called as each episode ends (done: episodes, or transitions with a budget).
    `record=False` keeps only each episode's totals (evaluation; no transitions budget then).
    """
    if (episodes is None) == (transitions is None):
        raise ValueError("give exactly one of episodes / transitions")
    if transitions is not None and not record:
        raise ValueError("a transitions budget needs the steps recorded")
    total = episodes if episodes is not None else transitions
    done: dict[int, Episode] = {}
    live: dict[int, Episode] = {}  # slot -> episode in progress
    finished_steps = 0

    def need_more() -> bool:
        if episodes is not None:
            return len(done) + len(live) < episodes
        # Live episodes only grow, so once done + live steps reach the budget, episodes 0..k-1 cover it.
        return finished_steps + sum(ep.length for ep in live.values()) < transitions

    def start(slot: int) -> None:
        k = len(done) + len(live)
        rng = np.random.default_rng([seed, k])
        options = reset_options(rng) if reset_options is not None else None
        reset_seed = seed * RESET_SEED_STRIDE + k
        obs, info = (envs[slot].reset(seed=reset_seed) if options is None
                     else envs[slot].reset(seed=reset_seed, options=options))
        live[slot] = Episode(k, reset_seed, obs, info, rng, record)

    for slot in range(len(envs)):
        if need_more():
            start(slot)
    while live:
        slots = sorted(live)
        actions = np.asarray(policy([live[s] for s in slots]))
        if actions.shape[0] != len(slots):
            raise ValueError(f"policy returned {actions.shape[0]} actions for {len(slots)} observations")
        for slot, action in zip(slots, actions, strict=True):
            ep = live[slot]
            obs, reward, terminated, truncated, info = envs[slot].step(action)
            ep.step(action, obs, reward, terminated, truncated, info)
            if terminated or truncated:
                del live[slot]
                done[ep.k] = ep
                finished_steps += ep.length
                if progress is not None:
                    progress(min(finished_steps, total) if transitions is not None else len(done), total)
                if need_more():
                    start(slot)
    return _within(sorted(done.values(), key=lambda ep: ep.k), transitions)


def _within(episodes: list[Episode], transitions: int | None) -> list[Episode]:
    """The episodes that make up a transitions budget, the last one cut at it."""
    if transitions is None:
        return episodes
    out, steps = [], 0
    for ep in episodes:
        if steps >= transitions:
            break
        if ep.length > transitions - steps:
            ep.cut(transitions - steps)
        out.append(ep)
        steps += ep.length
    return out
