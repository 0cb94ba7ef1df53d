"""MeerKAT: astrokat observation file (YAML) and katpoint catalogue (CSV), ``meerkat-astrokat``.

The YAML has the keys of the astrokat template (``instrument``, ``horizon``, ``durations``,
``observation_loop``); each target line reads::

    name=<name>, radec=<HH:MM:SS.sss DD:MM:SS.ss>, tags=<target|gaincal|bpcal|fluxcal>, duration=<s>

with ``, cadence=<s>`` on gain calibrators when the schedule gives a cadence
(``meta['cadence_s']`` or a ``cadence_s`` column). With a cadence, astrokat inserts the gain
calibrator itself, so each source is listed once; without one, every scan is listed in
observing order. The catalogue (``name, radec <tags>, ra, dec``) lists each source once.

Choices that are not from an astrokat reference:

* ``LST`` is the window from the first scan's LST to the end of the last scan (from
  ``lst_start``, else from the start time and the MeerKAT longitude); ``0-23.99`` for a plan
  without times.
* ``product`` defaults to ``c856M4k`` at L band (as in the template) and ``c544M4k`` at UHF;
  at S band it is left out unless ``meta['product']`` is set.
* ``integration_time`` 8 s and ``horizon`` 20 deg unless ``meta['integration_time_s']`` or
  ``meta['horizon_deg']`` say otherwise.
"""

import math
from pathlib import Path

from ..errors import PisoError
from ._common import (
    SIDEREAL_RATE,
    ceil_seconds,
    check_schedule,
    format_dec,
    format_ra,
    gmst_hours,
    kinds,
    optional,
    source_names,
    start_time,
    total_duration,
    write_files,
)

MEERKAT_LON_DEG = 21.44389  # FACTS section 0 (SARAO specification)
TAGS = {"target": "target", "phase": "gaincal", "flux": "fluxcal", "bandpass": "bpcal"}
BANDS = {"l": "l", "uhf": "u", "u": "u", "s": "s", "x": "x"}
PRODUCTS = {"l": "c856M4k", "u": "c544M4k"}
MAX_NAME = 32


def _band(meta):
    band = str(meta.get("band") or "").strip().lower()
    if band not in BANDS:
        raise PisoError(f"meerkat-astrokat: band {meta.get('band')!r} is not one of L, UHF, S, X")
    return BANDS[band]


def _lst_window(schedule):
    """``'start-end'`` LST hours covering the plan."""
    lst = optional(schedule, "lst_start")[0]
    if lst is None:
        t0 = start_time(schedule)
        if t0 is None:
            return "0-23.99"
        lst = (gmst_hours(t0) + MEERKAT_LON_DEG / 15) % 24
    end = (lst + total_duration(schedule) * SIDEREAL_RATE / 3600) % 24
    # Widen to the 0.01 h grid so the rounded window still covers the plan.
    return f"{int(lst * 100) / 100:.2f}-{(int(end * 100) + 1) / 100 % 24:.2f}"


def _cadence(schedule):
    col = optional(schedule, "cadence_s")
    meta = schedule.meta.get("cadence_s")
    return [c if c is not None else meta for c in col]


def _rows(schedule):
    """(name, ra, dec, tags, duration, cadence) per target-list line, and the catalogue rows."""
    names, first = source_names(schedule, maxlen=MAX_NAME, target_prefix="PISO_")
    kind = kinds(schedule)
    cadence = _cadence(schedule)
    use_cadence = any(c is not None for c, k in zip(cadence, kind) if k == "phase")
    loop, catalogue = [], []
    for i in range(len(schedule)):
        ra, dec = format_ra(schedule["ra_deg"][i], 3), format_dec(schedule["dec_deg"][i], 2, plus=False)
        tag = TAGS[kind[i]]
        if first[i]:
            catalogue.append((names[i], tag, ra, dec))
        if use_cadence and not first[i]:
            continue  # astrokat repeats the source itself
        cad = cadence[i] if (use_cadence and kind[i] == "phase") else None
        loop.append((names[i], ra, dec, tag, float(schedule["exposure_s"][i]), cad))
    return loop, catalogue


def render_obsfile(schedule):
    """The astrokat observation YAML of ``schedule`` (text)."""
    check_schedule(schedule, "meerkat-astrokat", telescopes=("meerkat", "meerkat+"))
    meta = schedule.meta
    band = _band(meta)
    product = meta.get("product") or PRODUCTS.get(band)
    loop, _ = _rows(schedule)
    t0 = start_time(schedule)
    event = meta.get("event") or "unnamed event"
    lines = [
        f"# astrokat observation file written by piso for {event} (YAML; spaces, no tabs).",
        "# Target line: name=<name>, radec=<HH:MM:SS.f DD:MM:SS.f>, tags=<...>, duration=<s>[, cadence=<s>]",
        "# duration is time on source; obs_duration includes slews where the plan knows them.",
        "instrument:",
        f"  band: {band}",
    ]
    if product:
        lines.append(f"  product: {product}")
    else:
        lines.append("  # product: set the correlator product for this band")
    lines += [
        f"  integration_time: {_number(meta.get('integration_time_s', 8))}  # s",
        f"horizon: {_number(meta.get('horizon_deg', 20))}  # deg",
        "durations:",
        f"  obs_duration: {ceil_seconds(total_duration(schedule))}  # s",
    ]
    if t0 is not None:
        lines.append(f"  start_time: {t0:%Y-%m-%d %H:%M:%S}  # UTC; planning/simulation only")
    lines += [
        "observation_loop:",
        f"  - LST: {_lst_window(schedule)}",
        "    target_list:",
    ]
    for name, ra, dec, tag, duration, cadence in loop:
        # rounded up to 0.1 s: never less time on source than planned
        line = f"      - name={name}, radec={ra} {dec}, tags={tag}, duration={math.ceil(duration * 10 - 1e-6) / 10:.1f}"
        if cadence is not None:
            line += f", cadence={float(cadence):.1f}"
        lines.append(line)
    return "\n".join(lines) + "\n"


def render_catalogue(schedule):
    """The katpoint CSV catalogue of ``schedule``: one line per source."""
    check_schedule(schedule, "meerkat-astrokat", telescopes=("meerkat", "meerkat+"))
    _, catalogue = _rows(schedule)
    lines = [
        "# katpoint CSV catalogue written by piso: [name], tags, ra, dec (first tag = coordinate type radec).",
        "# J2000 astrometric coordinates.",
    ]
    lines += [f"{name}, radec {tag}, {ra}, {dec}" for name, tag, ra, dec in catalogue]
    return "\n".join(lines) + "\n"


def _number(value):
    value = float(value)
    return str(int(value)) if value.is_integer() else f"{value:g}"


def paths(path):
    """The YAML path and the catalogue beside it (same stem, ``.csv``)."""
    path = Path(path)
    if path.suffix.lower() == ".csv":
        raise PisoError(f"{path}: give the YAML path (e.g. plan.yaml); the .csv catalogue is written beside it")
    return path, path.with_suffix(".csv")


def write(schedule, path, *, force=False):
    """Write the observation YAML to ``path`` and the catalogue to ``path`` with ``.csv``."""
    return write_files(files(schedule, path), force=force)


def files(schedule, path):
    """``{path: text}`` of the observation YAML and the catalogue beside it."""
    yaml_path, csv_path = paths(path)
    return {yaml_path: render_obsfile(schedule), csv_path: render_catalogue(schedule)}
