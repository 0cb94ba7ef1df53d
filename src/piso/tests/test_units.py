import astropy.units as u
import pytest
from hypothesis import given, strategies as st

from piso.errors import PisoError
from piso.units import parse_quantity


@pytest.mark.parametrize(
    "text, unit, expected",
    [("7.5h", u.s, 27000), ("11arcmin", u.deg, 11 / 60), ("3 GHz", u.MHz, 3000), (240, u.s, 240),
     ("14", u.arcmin, 14), ("240", (u.s, u.s), 240)],
)
def test_parse(text, unit, expected):
    unit, default = unit if isinstance(unit, tuple) else (unit, None)
    assert parse_quantity(text, unit, default_unit=default).value == pytest.approx(expected)


@pytest.mark.parametrize("text, unit", [("7.5", u.s), ("3", u.GHz), ("200", u.Mpc), (" -1 ", u.s)])
def test_number_without_unit_is_refused(text, unit):
    """A duration, frequency or distance typed without its unit is an error, not a silent default."""
    with pytest.raises(PisoError, match="has no unit"):
        parse_quantity(text, unit, name="--x")


@pytest.mark.parametrize("text", ["abc", "7.5 parsecs-ish", "3 Jy"])
def test_bad_text_names_the_option(text):
    with pytest.raises(PisoError, match="--time"):
        parse_quantity(text, u.s, name="--time")


@given(st.floats(min_value=1e-3, max_value=1e6, allow_nan=False))
def test_round_trip_hours(x):
    assert parse_quantity(f"{x!r}h", u.s).value == pytest.approx(x * 3600, rel=1e-12)
