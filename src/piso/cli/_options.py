"""Shared command-line option parsing (quantities with units) and checks across options."""

import argparse

import astropy.units as u

from ..errors import PisoError
from ..units import check_range, parse_quantity

_LIMITS = {
    # physical type: (minimum, strictly above it?, maximum)
    "time": (0 * u.s, False, 1 * u.yr),
    "frequency": (0 * u.Hz, True, None),
    "length": (0 * u.m, False, None),
}


def quantity(unit, name, *, minimum=None, maximum=None):
    """An argparse ``type`` reading a quantity such as ``7.5h``; errors become one-line messages.

    The unit is required (``--time 7.5`` is refused). Durations must lie in [0, 1 yr],
    frequencies be positive and distances not negative unless ``minimum``/``maximum`` say
    otherwise; every value must be finite.
    """
    unit = u.Unit(unit)
    low, strict, high = _LIMITS.get(str(unit.physical_type), (None, False, None))
    if minimum is not None:
        low, strict = u.Quantity(minimum), False
    if maximum is not None:
        high = u.Quantity(maximum)

    def parse(text):
        try:
            q = parse_quantity(text, unit, name=name)
            return check_range(q, name, minimum=low, maximum=high, inclusive=not strict, text=repr(text))
        except PisoError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = f"quantity in {unit}"
    return parse


class Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Help that shows defaults and keeps the description's line breaks."""


def _get(args, name):
    return getattr(args, name, None)


def check_args(args):
    """Refuse options that are each fine but do not fit together (any sub-command).

    Raises
    ------
    PisoError
        Naming the options, e.g. ``--min-exposure 2h is longer than --time 1h``.
    """
    budget, shortest, cap = _get(args, "time"), _get(args, "min_exposure"), _get(args, "cap")
    if isinstance(budget, u.Quantity) and budget <= 0:
        raise PisoError(f"--time must be longer than 0 s, got {budget.to(u.h):g}")
    if isinstance(budget, u.Quantity) and isinstance(shortest, u.Quantity) and shortest > budget:
        raise PisoError(f"--min-exposure {shortest.to(u.min):g} is longer than --time {budget.to(u.h):g}")
    if isinstance(cap, u.Quantity):
        if cap <= 0:
            raise PisoError(f"--cap must be longer than 0 s, got {cap:g}")
        if isinstance(shortest, u.Quantity) and cap < shortest:
            raise PisoError(f"--cap {cap.to(u.min):g} is shorter than --min-exposure {shortest.to(u.min):g}")
    for name, low in (("chunk_rows", 1), ("max_rows", 1), ("workers", 0 if _get(args, "tool") == "campaign" else 1),
                      ("n", 1)):
        value = _get(args, name)
        if isinstance(value, int) and not isinstance(value, bool) and value < low:
            raise PisoError(f"--{name.replace('_', '-')} must be at least {low}, got {value}")
    threads = _get(args, "threads")
    if isinstance(threads, int) and not isinstance(threads, bool) and threads < 1:
        raise PisoError(f"--threads must be at least 1, got {threads}")
    limit = _get(args, "limit")
    if isinstance(limit, int) and limit < 0:
        raise PisoError(f"--limit must not be negative, got {limit}")
    for name, low, high in (("level", 0, 1), ("cutoff", 0, 1)):
        value = _get(args, name)
        if isinstance(value, float) and not low < value < high:
            raise PisoError(f"--{name} must be between {low} and {high} (exclusive), got {value:g}")
    _check_frequency(args)


def _check_frequency(args):
    """``--frequency`` must lie in the chosen band."""
    freq = _get(args, "frequency")
    if not isinstance(freq, u.Quantity) or not hasattr(args, "telescope") or _get(args, "band") is None:
        return
    telescope, band_name = _get(args, "telescope") or "vla", args.band
    if isinstance(telescope, (list, tuple)):  # piso plan --telescope NAME[:BAND[:TIME]] (repeatable)
        if len(telescope) != 1:
            return
        name, _, rest = str(telescope[0]).partition(":")
        telescope, band_name = name, rest.split(":")[0] or band_name
    try:
        from ..telescopes import get_telescope

        band = get_telescope(telescope).band(band_name)
    except PisoError:
        return  # the command itself reports an unknown telescope or band
    if not band.low <= freq <= band.high:
        raise PisoError(f"--frequency {freq.to(u.GHz):g} is outside band {band.name} of "
                        f"{telescope} ({band.low.to(u.GHz):g} to {band.high.to(u.GHz):g}); "
                        "give a frequency in the band or another --band")
