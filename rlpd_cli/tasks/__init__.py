"""The task registry: task name → env, dataset, reward transform, horizon, score, preset (`registry.py`), and
the `Task` a run trains on (`task.py`). See registry.py for every task's choices.

Import-light: `from rlpd_cli.tasks import get_task` imports no gymnasium/mujoco until a task is built.
"""

from rlpd_cli.tasks.registry import check_planned_data, get_task, list_tasks, remade_data, task_names

__all__ = ["check_planned_data", "get_task", "list_tasks", "remade_data", "task_names"]
