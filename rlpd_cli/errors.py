"""Every user-facing failure is one of these; the CLI prints the message as one red line."""

from __future__ import annotations


class RlpdError(Exception):
    """Base of every error a user can cause or fix. `hint` says what to do."""

    exit_code = 1

    def __init__(self, message: str, hint: str | None = None):
        super().__init__(message)
        self.message = message
        self.hint = hint

    def __str__(self) -> str:
        return self.message if not self.hint else f"{self.message}\n  hint: {self.hint}"


class UsageError(RlpdError):
    """A bad command line: an unknown option value, a path that is not there, a folder without runs."""

    exit_code = 2


class SuiteError(RlpdError):
    """A suite file (or a --set override) is malformed or names something unknown."""

    exit_code = 2


class TaskError(RlpdError):
    """An unknown task, or a task whose env cannot be built."""

    exit_code = 2


class DatasetError(RlpdError):
    """A dataset is missing, corrupt, empty, or does not match its env."""


class DatasetNameError(DatasetError):
    """A dataset or body name, or a dataset path, given on the command line that does not exist (usage: 2)."""

    exit_code = 2


class RunFailed(RlpdError):
    """One or more runs of a launch failed; the summary has been printed."""


class Diverged(RlpdError):
    """Training produced non-finite losses or Q-values."""

    def __init__(self, step: int, what: str):
        super().__init__(f"training diverged at step {step}: {what} is not finite")
        self.step = step
