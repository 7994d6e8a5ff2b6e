"""The learner dispatch: `config.algo` picks the learner module; the calls below follow the agent's own config.

Every module here meets the contract of `kit.Learner`. A new learner is its one module plus one line in
`LEARNERS` (every algo not named there is the SAC family's: RLPD, SACfD, SAC and their ablations).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rlpd_cli.agents import bc, calql, iql, sac
from rlpd_cli.agents.checkpoint import CheckpointError, load_agent, save_agent
from rlpd_cli.agents.config import AgentConfig
from rlpd_cli.agents.kit import Learner
from rlpd_cli.agents.sac import Agent

LEARNERS: dict[str, Learner] = {
    "iql_finetune": iql,
    "bc": bc,
    "calql": calql,
}


def family(config: AgentConfig) -> Learner:
    """The learner module of `config` (sac for every SAC-family algo)."""
    return LEARNERS.get(config.algo, sac)


def create_agent(config: AgentConfig, obs_dim: int | tuple[int, ...], act_dim: int, seed: int) -> Any:
    """A fresh agent; the same (config, dims, seed) always gives the same parameters."""
    return family(config).create_agent(config, obs_dim, act_dim, seed)


def update(agent: Any, batch: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    """One jitted training call on a [utd, batch_size, ...] batch; the agent passed in is donated."""
    return family(agent.config).update(agent, batch)


def sample_actions(agent: Any, observations: np.ndarray) -> tuple[Any, np.ndarray]:
    return family(agent.config).sample_actions(agent, observations)


def eval_actions(agent: Any, observations: np.ndarray) -> np.ndarray:
    return family(agent.config).eval_actions(agent, observations)


def train_metrics(config: AgentConfig) -> tuple[str, ...]:
    """The metrics train.csv keeps for `config`'s learner (pass to `RunDir.train_log`)."""
    return family(config).TRAIN_METRICS


__all__ = ["LEARNERS", "Agent", "CheckpointError", "create_agent", "eval_actions", "family", "load_agent",
           "sample_actions", "save_agent", "train_metrics", "update"]
