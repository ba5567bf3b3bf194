"""``int_at_least``: the one "integer ≥ low" rule and its one-line message."""

from __future__ import annotations

import pytest

from adrl.errors import ConfigError, int_at_least


def test_returns_an_integer_at_or_above_low() -> None:
    assert int_at_least("batch_size", 1, 1) == 1
    assert int_at_least("seed", 7, 0) == 7


@pytest.mark.parametrize(("value", "message"), [
    (0, "batch_size=0 must be an integer >= 1"),
    (1.5, "batch_size=1.5 must be an integer >= 1"),
    (2.0, "batch_size=2.0 must be an integer >= 1"),  # a float is not an integer by default
    (True, "batch_size=True must be an integer >= 1"),
    ("3", "batch_size='3' must be an integer >= 1"),
])
def test_refusals_name_the_field_and_the_range(value: object, message: str) -> None:
    with pytest.raises(ConfigError) as err:
        int_at_least("batch_size", value, 1)
    assert str(err.value) == message


def test_integral_floats_only_when_asked() -> None:
    assert int_at_least("spec key 'retries'", 2.0, 0, integral_float=True) == 2
    assert type(int_at_least("spec key 'retries'", 1e4, 0, integral_float=True)) is int
    with pytest.raises(ConfigError, match=r"^spec key 'retries'=2.5 must be an integer >= 0$"):
        int_at_least("spec key 'retries'", 2.5, 0, integral_float=True)
    with pytest.raises(ConfigError, match=r"^spec key 'retries'=-1 must be an integer >= 0$"):
        int_at_least("spec key 'retries'", -1.0, 0, integral_float=True)
