"""Quantities from text, as typed on a command line (``7.5h``, ``11arcmin``, ``3GHz``)."""

import re

import astropy.units as u

from .errors import PisoError

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def parse_quantity(text, unit, *, name="value", default_unit=None):
    """Parse ``text`` such as ``'7.5h'`` or ``'11 arcmin'`` into a Quantity in ``unit``.

    Parameters
    ----------
    text : str, float or `~astropy.units.Quantity`
        The value. A bare number takes ``default_unit`` (or ``unit``).
    unit : `~astropy.units.UnitBase` or str
        Unit to convert to; the value must be convertible.
    name : str
        What the value is, for the error message (e.g. ``'--time'``).
    default_unit : `~astropy.units.UnitBase` or str, optional
        Unit of a bare number; defaults to ``unit``.

    Returns
    -------
    `~astropy.units.Quantity`

    Raises
    ------
    PisoError
        If the text is not a number with a unit convertible to ``unit``.
    """
    unit = u.Unit(unit)
    default_unit = unit if default_unit is None else u.Unit(default_unit)
    if isinstance(text, u.Quantity):
        q = text
    elif isinstance(text, (int, float)):
        q = text * default_unit
    else:
        match = _NUMBER.match(str(text))
        if not match:
            raise PisoError(f"{name}: cannot read {text!r} as a number with a unit (e.g. '7.5h')")
        value, unit_text = match.groups()
        try:
            q = float(value) * (u.Unit(unit_text) if unit_text else default_unit)
        except ValueError:
            raise PisoError(f"{name}: unknown unit {unit_text!r} in {text!r}") from None
    try:
        return q.to(unit)
    except u.UnitConversionError:
        raise PisoError(f"{name}: {text!r} is not convertible to {unit}") from None
