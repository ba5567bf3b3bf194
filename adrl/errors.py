"""Exceptions users can act on: each names the field or file at fault in one line."""


class ConfigError(ValueError):
    """Invalid user input (a config field, a CLI flag, a sweep spec key).

    The message is one line naming the field and the allowed values, e.g.
    ``aux_delay=7 must be < delay=5``.
    """


class EnvUnavailableError(ConfigError):
    """An environment id that cannot run on this installation; the message names an alternative."""


class DivergenceError(RuntimeError):
    """A trial whose losses became NaN or infinite; the sweep retries then records it as failed."""
