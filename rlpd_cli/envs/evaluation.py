"""Evaluation: a batch of envs stepped in lockstep, the policy called once per step on [n, obs_dim].

Episode i of an evaluation with seed s always resets with seed `s * 1_000_003 + i`, whichever env slot runs
it, so results are deterministic for a seed (and a deterministic policy) independent of the batch width.
A slot that finishes its episode starts the next pending one; the policy only sees the live slots.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass
class EpisodeStats:
    returns: np.ndarray  # env reward summed per episode
    lengths: np.ndarray
    successes: np.ndarray  # info['success'] at any step (False where the env reports none)
    has_success: bool  # did the env report info['success'] at all
    dense_returns: np.ndarray  # info['dense_reward'] summed (binary Adroit), NaN where absent


def run_episodes(envs: list, policy: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int) -> EpisodeStats:
    """Run `episodes` episodes on `envs` (reused; at most len(envs) at a time)."""
    returns = np.zeros(episodes)
    lengths = np.zeros(episodes, np.int64)
    successes = np.zeros(episodes, bool)
    dense = np.full(episodes, np.nan)
    has_success = False
    next_episode = 0
    live: dict[int, tuple[int, np.ndarray]] = {}  # slot -> (episode index, current obs)

    def start(slot: int) -> None:
        nonlocal next_episode
        if next_episode >= episodes:
            return
        obs, _ = envs[slot].reset(seed=seed * 1_000_003 + next_episode)
        live[slot] = (next_episode, obs)
        next_episode += 1

    for slot in range(min(len(envs), episodes)):
        start(slot)
    while live:
        slots = sorted(live)
        batch = np.stack([live[s][1] for s in slots]).astype(np.float32)
        actions = np.asarray(policy(batch))
        if actions.shape[0] != len(slots):
            raise ValueError(f"policy returned {actions.shape[0]} actions for {len(slots)} observations")
        for slot, action in zip(slots, actions, strict=True):
            ep, _ = live[slot]
            obs, reward, terminated, truncated, info = envs[slot].step(action)
            returns[ep] += float(reward)
            lengths[ep] += 1
            if "success" in info:
                has_success = True
                successes[ep] |= bool(info["success"])
            if "dense_reward" in info:
                dense[ep] = (0.0 if np.isnan(dense[ep]) else dense[ep]) + float(info["dense_reward"])
            if terminated or truncated:
                del live[slot]
                start(slot)
            else:
                live[slot] = (ep, obs)
    return EpisodeStats(returns, lengths, successes, has_success, dense)
