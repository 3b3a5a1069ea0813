"""The one exception type for user mistakes, and the checks that raise it.

The CLI prints a ConfigError on one line (parameter, value, what is allowed) and exits with status 2.
"""

import math

from hydra.errors import CompactHydraException


class ConfigError(ValueError):
    """A parameter has a value the engine cannot accept."""

    def __init__(self, parameter: str, value, allowed: str, message: str | None = None):
        self.parameter, self.value, self.allowed = parameter, value, allowed
        super().__init__(message or f"{parameter}={value!r} is not allowed: expected {allowed}")

    def __reduce__(self):
        # from a worker process (a session in the pool) the same error arrives, whatever the subclass's __init__ takes
        return _rebuilt, (type(self), self.args, self.__dict__)


def _rebuilt(cls, args, state):
    err = cls.__new__(cls, *args)
    err.args = args
    err.__dict__.update(state)
    return err


class TaskFailed(CompactHydraException):
    """A job that failed inside a submitit (Slurm) task, as one line naming its set-up and the task's log.
    Pickled in the task, it arrives in the launching process through _arrived, which has that process print
    the line alone."""

    def __reduce__(self):
        return _arrived, (str(self),)


def _arrived(message: str) -> TaskFailed:
    _one_line_task_failures()
    return TaskFailed(message)


def _one_line_task_failures() -> None:
    """In the launching process, once a TaskFailed has arrived: Hydra's sweeper writes "Error executing job
    with overrides: [...]" before raising a failed job's exception, then adds a hint about HYDRA_FULL_ERROR;
    a TaskFailed is already one line naming the set-up and the task's log (which has the traceback), so that
    line alone is printed and the command exits with status 1. Any other failure keeps Hydra's output, and
    HYDRA_FULL_ERROR=1 keeps it for every failure."""
    import os
    import sys

    from hydra.core.utils import JobReturn, JobStatus

    hydra_return_value = JobReturn.return_value
    if os.environ.get("HYDRA_FULL_ERROR") == "1" or getattr(hydra_return_value.fget, "one_line", False):
        return

    def return_value(self):
        if self.status == JobStatus.FAILED and isinstance(self._return_value, TaskFailed):
            print(self._return_value, file=sys.stderr, flush=True)
            raise SystemExit(1)
        return hydra_return_value.fget(self)

    return_value.one_line = True
    JobReturn.return_value = property(return_value, hydra_return_value.fset)


def check(ok: bool, parameter: str, value, allowed: str) -> None:
    if not ok:
        raise ConfigError(parameter, value, allowed)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def number(name: str, value) -> float:
    """A finite number (an int is welcome)."""
    check(_is_number(value), name, value, "a finite number")
    return float(value)


def positive(name: str, value) -> float:
    check(_is_number(value) and value > 0, name, value, "a finite number > 0")
    return float(value)


def probability(name: str, value) -> float:
    """A probability in [0, 1): the epsilons (1 would never follow the policy)."""
    check(_is_number(value) and 0 <= value < 1, name, value, "a probability in [0, 1)")
    return float(value)


def integer(name: str, value, minimum: int = 1) -> int:
    """An integer >= minimum (sizes: > 0)."""
    allowed = "an integer > 0" if minimum == 1 else f"an integer >= {minimum}"
    check(isinstance(value, int) and not isinstance(value, bool) and value >= minimum, name, value, allowed)
    return value
