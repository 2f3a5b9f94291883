import pytest

from tiptrack.errors import InputError
from tiptrack.units import parse_duration, parse_length


@pytest.mark.parametrize(
    ("text", "seconds"), [("3h", 10800.0), ("60", 60.0), ("90min", 5400.0), ("250ms", 0.25), ("1.5e1s", 15.0)]
)
def test_durations(text: str, seconds: float) -> None:
    assert parse_duration(text) == pytest.approx(seconds)


@pytest.mark.parametrize("text", ["", "abc", "3 parsecs", "-5s", "0"])
def test_bad_durations_name_the_value(text: str) -> None:
    with pytest.raises(InputError, match="duration"):
        parse_duration(text, where="--duration")


def test_lengths() -> None:
    assert parse_length("24mm") == pytest.approx(0.024)
    assert parse_length("0.15") == pytest.approx(0.15)
