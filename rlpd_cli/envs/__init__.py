"""The task registry, env factories, wrappers and evaluation. See registry.py for every task's choices.

Import-light: `from rlpd_cli.envs import get_task` imports no gymnasium/mujoco until a task is built.
"""

from rlpd_cli.envs.registry import get_task, list_tasks, task_names

__all__ = ["get_task", "list_tasks", "task_names"]
