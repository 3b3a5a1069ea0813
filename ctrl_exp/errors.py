"""The one exception type for user mistakes: the CLI prints it on one line and exits non-zero."""


class ConfigError(ValueError):
    """A parameter has a value the engine cannot accept."""

    def __init__(self, parameter: str, value, allowed: str):
        self.parameter, self.value, self.allowed = parameter, value, allowed
        super().__init__(f"{parameter}={value!r} is not allowed: expected {allowed}")


def check(ok: bool, parameter: str, value, allowed: str) -> None:
    if not ok:
        raise ConfigError(parameter, value, allowed)
