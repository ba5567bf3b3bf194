"""Exceptions users can act on: each names the field or file at fault in one line.

:func:`int_at_least` is the one "integer ≥ low" check (configs, agents' and learners' Hyperparams).
"""


class ConfigError(ValueError):
    """Invalid user input (a config field, a CLI flag, a sweep spec key).

    The message is one line naming the field and the allowed values, e.g.
    ``aux_delay=7 must be < delay=5``.
    """


class EnvUnavailableError(ConfigError):
    """An environment id that cannot run on this installation; the message names an alternative."""


class DivergenceError(RuntimeError):
    """A trial whose losses became NaN or infinite; the sweep retries then records it as failed."""


def int_at_least(name: str, value: object, low: int, *, integral_float: bool = False) -> int:
    """The one "integer ≥ low" rule: ``value`` back as an int, or a ConfigError naming the field.

    The message reads ``{name}={value!r} must be an integer >= {low}``.

    Args:
        name: the field as the message names it: ``"batch_size"``, or ``"spec key 'retries'"``.
        value: the value to check; a bool is not an integer.
        low: the smallest value allowed.
        integral_float: also accept a float with an integral value (``2.0``, YAML's ``1e4``),
            returned as an int.

    Raises:
        ConfigError: ``value`` is not an integer, or is below ``low``.
    """
    if integral_float and isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"{name}={value!r} must be an integer >= {low}")
    return value
