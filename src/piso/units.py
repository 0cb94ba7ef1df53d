"""Quantities from text, as typed on a command line (``7.5h``, ``11arcmin``, ``3GHz``), and
plain values of Quantities at the package's boundaries."""

import math
import re

import astropy.units as u
import numpy as np

from .errors import PisoError

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:inf|nan))\s*(.*?)\s*$",
                     re.IGNORECASE)

_EXAMPLES = {"time": "7.5h", "frequency": "3GHz", "length": "200Mpc", "angle": "11arcmin"}


def _example(unit):
    return _EXAMPLES.get(str(unit.physical_type), f"1 {unit}")


def needs_unit(unit):
    """Whether a bare number typed for ``unit`` is refused (all but angles and plain numbers)."""
    unit = u.Unit(unit)
    return not (unit.physical_type in ("dimensionless", "angle"))


def parse_quantity(text, unit, *, name="value", default_unit=None):
    """Parse ``text`` such as ``'7.5h'`` or ``'11 arcmin'`` into a Quantity in ``unit``.

    Parameters
    ----------
    text : str, float or `~astropy.units.Quantity`
        The value. A number (int/float) takes ``default_unit`` (or ``unit``). A string
        must carry its unit (``'7.5'`` for a duration is refused: it once meant 7.5 s
        and gave an empty block), except for angles (arcmin by convention) and
        dimensionless values, or when ``default_unit`` is given.
    unit : `~astropy.units.UnitBase` or str
        Unit to convert to; the value must be convertible.
    name : str
        What the value is, for the error message (e.g. ``'--time'``).
    default_unit : `~astropy.units.UnitBase` or str, optional
        Unit of a bare number; defaults to ``unit``. Giving it allows bare numbers.

    Returns
    -------
    `~astropy.units.Quantity`

    Raises
    ------
    PisoError
        If the text is not a number with a unit convertible to ``unit``.
    """
    unit = u.Unit(unit)
    bare_ok = default_unit is not None or not needs_unit(unit)
    default_unit = unit if default_unit is None else u.Unit(default_unit)
    if isinstance(text, u.Quantity):
        q = text
    elif isinstance(text, (int, float)) and not isinstance(text, bool):
        q = text * default_unit
    else:
        match = _NUMBER.match(str(text))
        if not match:
            raise PisoError(f"{name}: cannot read {text!r} as a number with a unit (e.g. '{_example(unit)}')")
        value, unit_text = match.groups()
        if not unit_text and not bare_ok:
            raise PisoError(f"{name}: {text!r} has no unit; give one, e.g. '{value}{_short(unit)}' "
                            f"(a number alone is refused)")
        try:
            q = float(value) * (u.Unit(unit_text) if unit_text else default_unit)
        except ValueError:
            raise PisoError(f"{name}: unknown unit {unit_text!r} in {text!r}") from None
    try:
        return q.to(unit)
    except u.UnitConversionError:
        raise PisoError(f"{name}: {text!r} is not convertible to {unit}") from None


def _short(unit):
    return {"time": "h", "frequency": "GHz", "length": "Mpc"}.get(str(unit.physical_type), str(unit))


def check_range(q, name, *, minimum=None, maximum=None, inclusive=True, text=None):
    """Refuse a non-finite quantity or one outside ``[minimum, maximum]`` (a PisoError naming ``name``)."""
    shown = text if text is not None else f"{q:g}"
    if not math.isfinite(float(q.value)):
        raise PisoError(f"{name}: {shown} is not a finite value")
    if minimum is not None:
        bad = q < minimum if inclusive else q <= minimum
        if bad:
            word = "at least" if inclusive else "more than"
            raise PisoError(f"{name}: {shown} is out of range; it must be {word} {minimum:g}")
    if maximum is not None and q > maximum:
        raise PisoError(f"{name}: {shown} is out of range; it must be at most {maximum:g}")
    return q


def value_in(x, unit, name):
    """``x`` in ``unit`` as a float array (a plain number is taken to be in ``unit``).

    Raises
    ------
    PisoError
        ``x`` is a Quantity of another kind (e.g. a length for a time), naming ``name``.
    """
    if isinstance(x, u.Quantity):
        try:
            return np.asarray(x.to_value(unit), dtype=float)
        except u.UnitConversionError:
            kind = str(u.Unit(unit).physical_type)
            raise PisoError(f"{name}: {x} is not {'an' if kind[0] in 'aeiou' else 'a'} {kind}") from None
    return np.asarray(x, dtype=float)
