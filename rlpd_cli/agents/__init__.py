"""The learner: one SAC-family agent whose config makes it RLPD, SACfD, SAC or an ablation."""

from rlpd_cli.agents.checkpoint import CheckpointError, load_agent, save_agent
from rlpd_cli.agents.sac import Agent, create_agent, eval_actions, sample_actions, update

__all__ = ["Agent", "CheckpointError", "create_agent", "eval_actions", "load_agent", "sample_actions", "save_agent",
           "update"]
