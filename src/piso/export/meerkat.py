"""MeerKAT: astrokat observation file (YAML) and katpoint catalogue (CSV), ``meerkat-astrokat``.

The YAML has the keys of the astrokat template (``instrument``, ``horizon``, ``durations``,
``observation_loop``); each target line reads::

    name=<name>[ | <alias>...], radec=<HH:MM:SS.sss DD:MM:SS.ss>, tags=<tags>, duration=<s>

with ``, cadence=<s>`` on gain calibrators when the schedule gives a cadence
(``meta['cadence_s']`` or a ``cadence_s`` column). With a cadence, astrokat inserts the gain
calibrator itself, so each source is listed once; without one (the default: the schedule's own
calibrator visits), every scan is listed in observing order. The catalogue
(``name | aliases, radec <tags>, ra, dec[, (flux model)]``) lists each source once.

* **Tags** as astrokat's own catalogues and observation files have them: a flux calibrator is
  ``bpcal fluxcal delaycal`` (the bandpass and delay calibrator of a MeerKAT block), a bandpass
  calibrator ``bpcal delaycal``, a phase calibrator ``gaincal``; a source with several roles
  carries all of them (with the tags of its entry in the astrokat catalogues) on every line, so
  katpoint sees one target per name.
* **Aliases and flux models** come from the calibrator lists (:mod:`piso.calibrators`): the
  astrokat catalogue entry (name, alias, katpoint flux model), else a power law through the
  source's list flux at the band edges (PB2017, or the ICRF3/RFC values).
* **Time**: ``start_time`` is the block start, and the ``LST`` window opens at its LST (astrokat
  checks the LST when it starts, before any set-up or slew). ``obs_duration`` is the plan's
  duration plus :func:`astrokat_margin` (astrokat's first slew, capture initialisation and
  per-scan slew overheads), so astrokat's own slower simulation still reaches the last scan;
  the LST window covers the same time.

Choices that are not from an astrokat reference:

* ``product`` defaults to ``c856M4k`` at L band (as in the template) and ``c544M4k`` at UHF;
  at S band it is left out unless ``meta['product']`` is set.
* ``integration_time`` 8 s unless ``meta['integration_time_s']`` says otherwise.
* ``horizon`` is the plan's elevation limit (``meta['horizon_deg']``, default 20 deg, astrokat's
  default) less :data:`HORIZON_MARGIN_DEG`: astrokat's slews differ from the plan's by seconds a
  scan, so it may reach a rising target a minute or two before the plan did, when it is still a
  little under the plan's limit; astrokat would skip it ("below horizon"). 2 deg covers ~8 min of
  a target rising at the sidereal rate's fastest (15 deg/h); the antennas go to 15 deg [R].
"""

import math
from functools import lru_cache
from pathlib import Path

import numpy as np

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
TAGS = {"target": ("target",), "phase": ("gaincal",), "flux": ("bpcal", "fluxcal", "delaycal"),
        "bandpass": ("bpcal", "delaycal")}
TAG_ORDER = ("target", "bpcal", "fluxcal", "delaycal", "gaincal", "polcal")

# astrokat simulate.py [V8]: 45 s default first slew, 3 s capture initialisation, 2.3 s slew
# initialisation per scan and an el settle of 8.1 s (2 s more than the 6.1 s az settle planned).
HORIZON_MARGIN_DEG = 2.0
FIRST_SLEW_S = 45.0
INIT_S = 3.0
PER_SCAN_S = 2.3 + 2.0
BANDS = {"l": "l", "uhf": "u", "u": "u", "s": "s", "x": "x"}
PRODUCTS = {"l": "c856M4k", "u": "c544M4k"}
MAX_NAME = 32


def _band(meta):
    band = str(meta.get("band") or "").strip().lower()
    if band not in BANDS:
        raise PisoError(f"meerkat-astrokat: band {meta.get('band')!r} is not one of L, UHF, S, X")
    return BANDS[band]


def astrokat_margin(schedule):
    """Seconds astrokat's simulation may need beyond the plan: first slew, initialisation and
    the slew overheads of every scan (a small excess only repeats the list's first scans)."""
    return FIRST_SLEW_S + INIT_S + PER_SCAN_S * len(schedule) + 0.005 * total_duration(schedule)


def obs_duration(schedule):
    """``obs_duration`` of the YAML: the plan's duration and the astrokat margin (whole seconds)."""
    return ceil_seconds(total_duration(schedule) + astrokat_margin(schedule))


def _lst_window(schedule):
    """``'start-end'`` LST hours from the YAML's start time to the end of ``obs_duration``."""
    t0 = start_time(schedule)
    if t0 is not None:
        lst = (gmst_hours(t0) + MEERKAT_LON_DEG / 15) % 24
    else:
        lst = optional(schedule, "lst_start")[0]
        if lst is None:
            return "0-23.99"
        lst = (lst - (optional(schedule, "slew_s")[0] or 0.0) * SIDEREAL_RATE / 3600) % 24
    end = (lst + obs_duration(schedule) * SIDEREAL_RATE / 3600) % 24
    # Widen to the 0.01 h grid so the rounded window still covers the plan.
    return f"{int(lst * 100) / 100:.2f}-{(int(end * 100) + 1) / 100 % 24:.2f}"


def _cadence(schedule):
    col = optional(schedule, "cadence_s")
    meta = schedule.meta.get("cadence_s")
    return [c if c is not None else meta for c in col]


def _band_edges_mhz(meta):
    from ..telescopes import get_telescope

    try:
        b = get_telescope("meerkat").band(str(meta.get("band") or "L"))
    except PisoError:
        return None
    return float(b.low.to_value("MHz")), float(b.high.to_value("MHz"))


@lru_cache(maxsize=4)
def _records(band):
    """Every calibrator a MeerKAT schedule may name, by normalised name or alias (first wins:
    the astrokat catalogues of the band, then ICRF3)."""
    from ..calibrators.readers import _norm
    from ..calibrators.select import _all_records
    from ..telescopes import get_telescope

    out = {}
    for rec in _all_records(get_telescope("meerkat"), band):
        for n in rec.names():
            out.setdefault(_norm(n), rec)
    return out


def calibrator_info(name, ra, dec, meta):
    """(aliases, catalogue tags, katpoint flux model text or None) of a calibrator by name.

    The record of the calibrator lists at the same position (within 1 arcmin); nothing if none.
    """
    from ..calibrators.flux import standard_flux
    from ..calibrators.readers import vlbi_flux
    from ..calibrators.readers import _norm
    from ..slew import great_circle_deg

    rec = _records(str(meta.get("band") or "L")).get(_norm(name))
    if rec is None:
        return (), (), None
    if great_circle_deg(rec.ra_deg, rec.dec_deg, ra, dec) > 1 / 60:
        return (), (), None
    aliases = tuple(a for a in rec.aliases if a and a != name)
    model = rec.flux_model
    vlbi = rec if rec.fluxes else None
    if not model and vlbi is None:
        from ..calibrators.select import _vlbi_counterparts

        vlbi = _vlbi_counterparts([rec])[0]
    if not model:
        edges = _band_edges_mhz(meta)
        if edges is not None:
            def flux(mhz):
                s = standard_flux(rec, mhz / 1000.0)
                return vlbi_flux(vlbi, mhz / 1000.0) if not np.isfinite(s) and vlbi is not None else s
            (f1, f2) = edges
            s1, s2 = flux(f1), flux(f2)
            if np.isfinite(s1) and np.isfinite(s2) and s1 > 0 and s2 > 0:
                b = (math.log10(s2) - math.log10(s1)) / (math.log10(f2) - math.log10(f1))
                a = math.log10(s1) - b * math.log10(f1)
                model = (f1, f2, a, b)
    text = None
    if model:
        fmin, fmax, *coef = model
        text = "(" + " ".join([f"{fmin:g}", f"{fmax:g}"] + [f"{c:.6g}" for c in coef]) + ")"
    return aliases, tuple(t for t in rec.tags if t in TAG_ORDER), text


def _rows(schedule):
    """(name, ra, dec, tags, duration, cadence) per target-list line, and the catalogue rows
    (name, tags, ra, dec, flux model)."""
    names, first = source_names(schedule, maxlen=MAX_NAME, target_prefix="PISO_")
    kind = kinds(schedule)
    cadence = _cadence(schedule)
    use_cadence = any(c is not None for c, k in zip(cadence, kind) if k == "phase")
    # every role of a source, and its list entry
    roles, info = {}, {}
    for i in range(len(schedule)):
        roles.setdefault(names[i], set()).update(TAGS[kind[i]])
        if kind[i] != "target" and names[i] not in info:
            info[names[i]] = calibrator_info(str(schedule["name"][i]), float(schedule["ra_deg"][i]),
                                             float(schedule["dec_deg"][i]), schedule.meta)
    labels, tags = {}, {}
    for n, r in roles.items():
        aliases, cat_tags, _ = info.get(n, ((), (), None))
        if "target" not in r:
            r = r | set(cat_tags)
        tags[n] = " ".join(t for t in TAG_ORDER if t in r)
        labels[n] = " | ".join((n,) + tuple(a for a in aliases if "," not in a and "|" not in a))
    loop, catalogue = [], []
    for i in range(len(schedule)):
        ra, dec = format_ra(schedule["ra_deg"][i], 3), format_dec(schedule["dec_deg"][i], 2, plus=False)
        n = names[i]
        if first[i]:
            catalogue.append((labels[n], tags[n], ra, dec, info.get(n, ((), (), None))[2]))
        if use_cadence and not first[i]:
            continue  # astrokat repeats the source itself
        cad = cadence[i] if (use_cadence and kind[i] == "phase") else None
        loop.append((labels[n], ra, dec, tags[n], float(schedule["exposure_s"][i]), cad))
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
        f"horizon: {_number(float(meta.get('horizon_deg', 20)) - HORIZON_MARGIN_DEG)}  # deg: the plan's "
        f"{_number(meta.get('horizon_deg', 20))} less {_number(HORIZON_MARGIN_DEG)} (astrokat's timing differs)",
        "durations:",
        f"  obs_duration: {obs_duration(schedule)}  # s: the plan and astrokat's slew margin",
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
        "# katpoint CSV catalogue written by piso: name | aliases, tags, ra, dec[, (flux model)]",
        "# (first tag = coordinate type radec; flux model: fmin fmax [MHz] and log10 S/Jy coefficients",
        "# in log10 nu/MHz). J2000 astrometric coordinates.",
    ]
    lines += [f"{name}, radec {tag}, {ra}, {dec}" + (f", {model}" if model else "")
              for name, tag, ra, dec, model in catalogue]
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
