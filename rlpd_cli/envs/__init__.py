"""Environments: wrappers (`wrappers.py`), dm_control as gymnasium envs (`dmc.py`), maze layouts (`mazes.py`),
batched evaluation (`evaluation.py`). Which env a task uses is the task registry's business (`rlpd_cli.tasks`)."""
