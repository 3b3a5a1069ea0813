"""The one exception type for user mistakes, and the checks that raise it.

The CLI prints a ConfigError on one line (parameter, value, what is allowed) and exits with status 2.
"""

import dataclasses
import math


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


def check(ok: bool, parameter: str, value, allowed: str) -> None:
    if not ok:
        raise ConfigError(parameter, value, allowed)


def _is_number(value) -> bool:
    """A finite int or float; an int too large for a float (a 400-digit integer) is not one (math.isfinite would
    raise OverflowError on it)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def as_declared(obj) -> None:
    """Every float field of a (frozen) dataclass as a float: ``1`` given for ``m: float`` is ``1.0``, so that one
    value is one configuration (one store key, the same bytes), whichever way it was written. Tuples of floats
    likewise; an int too large for a float is left for the checks to refuse."""
    for f in dataclasses.fields(obj):
        kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
        value = getattr(obj, f.name)
        if kind.startswith("float"):
            new = _float(value)
        elif kind.startswith("tuple[float") and isinstance(value, tuple):
            new = tuple(_float(v) for v in value)
        else:
            continue
        if new is not value:
            object.__setattr__(obj, f.name, new)


def _float(value):
    if isinstance(value, int) and not isinstance(value, bool):
        try:
            return float(value)
        except OverflowError:
            return value
    return 0.0 if isinstance(value, float) and value == 0.0 else value  # -0.0 is 0.0


def number(name: str, value) -> float:
    """A finite number (an int is welcome)."""
    check(_is_number(value), name, value, "a finite number")
    return float(value)


def positive(name: str, value) -> float:
    check(_is_number(value) and value > 0, name, value, "a finite number > 0")
    return float(value)


def integer(name: str, value, minimum: int = 1) -> int:
    """An integer >= minimum (sizes: > 0)."""
    allowed = "an integer > 0" if minimum == 1 else f"an integer >= {minimum}"
    check(isinstance(value, int) and not isinstance(value, bool) and value >= minimum, name, value, allowed)
    return value
