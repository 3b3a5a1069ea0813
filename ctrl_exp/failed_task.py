"""A job that failed inside a submitit (Slurm) task, told in the launching process as one line.

Apart from ctrl_exp.errors, whose checks the pool's workers import: this needs Hydra, which a worker does not.
"""

from hydra.errors import CompactHydraException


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
