"""Ctrl-C, kept where Python would drop it.

Numba compiles and loads the kernel through llvmlite, which calls back into Python from C (its object cache's
notifications). A SIGINT that lands in such a callback raises KeyboardInterrupt there, and Python can only print
it ("Exception ignored on calling ctypes callback function", with a traceback) and drop it: the run went on to the
end and exited 0, as if Ctrl-C had not been pressed. Within ``kept()`` (the command line's) such an interrupt is
taken silently, and ``check()`` raises it again at the runner's next safe point (after a kernel call, before a set-up
is written), so the command ends as any interrupted run does: status 130, one line, nothing half-written.
"""

from __future__ import annotations

import contextlib
import sys

_dropped = False


@contextlib.contextmanager
def kept():
    """Within: a KeyboardInterrupt that Python would report as unraisable and drop is kept (every other report is
    Python's). After: Python's hook again and nothing kept, so a later call in the same process (a notebook) starts
    clean."""
    global _dropped
    report = sys.unraisablehook

    def hook(unraisable) -> None:
        global _dropped
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            _dropped = True
            return
        report(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = report
        _dropped = False


def check() -> None:
    """Raise the KeyboardInterrupt that was dropped, if one was."""
    global _dropped
    if _dropped:
        _dropped = False
        raise KeyboardInterrupt
