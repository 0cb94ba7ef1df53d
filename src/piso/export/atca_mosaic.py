"""ATCA: mosaic pointing file (``.mos``) and its schedule (``.sch``), format ``atca-mosaic``.

One line per target (ATCA Users Guide, "How do I schedule a mosaic observation?")::

    d(RA) d(DEC) INT $FIELD

* d(RA) is a *coordinate* offset in degrees of polar rotation from the reference position
  (+15 means +1 h at any declination), so ``RA = RA_ref + d(RA)`` exactly; it is wrapped
  into [-180, 180). d(DEC) is in degrees. Both have 6 decimals (0.0036 arcsec in Dec).
* The reference position is the first target (it gets 0 0); it is given in the header and
  is the RA/Dec of the schedule's Mosaic scans (``Source=<file stem>``, ``ScanType=Mosaic``).
* INT is the number of integration cycles on the field, **drive time included**: caobs
  blanks the data during the predicted drive to a field (ATUG), so a field needs
  ``ceil((exposure + drive) / cycle)`` cycles to keep its planned time on source. The drive
  from the previous field is the ATCA slew model's (profile rates, 800 deg/min² acceleration,
  settle) on the az/el moves at the planned LST; a field right after a calibrator scan counts
  the plan's slew from that calibrator. The cycle time is ``meta['cycle_time_s']``,
  default 10 s (the CABB default cycle).
* Field names are ``BASE_n`` (n = 1, 2, ... in observing order; BASE from the file stem, at
  most 9 characters in all): the form MIRIAD ``uvsplit`` keeps together as one mosaic.
* ``$`` observes the fields in the listed order. Only targets go in; at most 2048 fields.
* The file name must be lowercase and end in ``.mos``.
* The ``.sch`` beside it (same stem) is the block: the calibrator scans (Dwell, as in
  ``atca-sched``) and, for each run of targets between them, one ``ScanType=Mosaic`` scan of
  this file whose ScanLength is the run's cycles (``INT`` x cycle). caobs continuing a
  mosaic where the previous Mosaic scan of the same file stopped is [R] (not checked here).

Unverified: whether caobs accepts ``#`` comment lines (used as in the reference example)
and 6-decimal offsets.
"""

import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..errors import PisoError
from ._common import check_schedule, format_dec, format_ra, hms_duration, kinds, optional, write_files
from .atca import MAX_NAME, render_scans
from .atca import scans as atca_scans

MAX_FIELDS = 2048
MAX_NAME = 9
DEFAULT_CYCLE_S = 10.0
ATCA_LAT_DEG = -30.312884694  # FACTS 3.1 [V9]


def check_path(path):
    """Raise PisoError unless the file name is lowercase and ends in ``.mos``."""
    name = Path(path).name
    if name != name.lower() or not name.endswith(".mos") or name == ".mos":
        raise PisoError(f"{path}: an ATCA mosaic file name must be lowercase and end in .mos")


def field_base(mosname, n_fields):
    """The ``BASE`` of ``BASE_n`` field names: letters and digits of the stem, short enough."""
    base = "".join(ch for ch in str(mosname) if ch.isalnum()) or "piso"
    return base[: MAX_NAME - 1 - len(str(max(1, n_fields)))] or "p"


def _azel(ha_deg, dec_deg, lat_deg=ATCA_LAT_DEG):
    ha, dec, lat = np.radians(ha_deg), np.radians(dec_deg), math.radians(lat_deg)
    sin_el = np.sin(dec) * math.sin(lat) + np.cos(dec) * math.cos(lat) * np.cos(ha)
    el = np.arcsin(np.clip(sin_el, -1, 1))
    az = np.arctan2(-np.cos(dec) * np.sin(ha), np.sin(dec) * math.cos(lat) - np.cos(dec) * math.sin(lat) * np.cos(ha))
    return np.degrees(az) % 360, np.degrees(el)


@lru_cache(maxsize=1)
def _model():
    from ..telescopes import get_telescope

    return get_telescope("atca").slew_model()


def drive_times(targets):
    """Seconds of driving to each target from the previous one (0 for the first), ATCA model."""
    model = _model()
    ra, dec = np.asarray(targets["ra_deg"], float), np.asarray(targets["dec_deg"], float)
    lst = optional(targets, "lst_start")
    out = [0.0]
    for i in range(1, len(targets)):
        if lst[i] is not None:
            az, el = _azel(np.array([lst[i] * 15 - ra[i - 1], lst[i] * 15 - ra[i]]), dec[[i - 1, i]])
            d_az = abs((az[1] - az[0] + 180) % 360 - 180)
            d_el = abs(el[1] - el[0])
        else:  # no time: the separation on both axes
            from ..slew import great_circle_deg

            d_az = d_el = float(great_circle_deg(ra[i - 1], dec[i - 1], ra[i], dec[i]))
        out.append(float(model.move_time(d_az, d_el)))
    return out


def _cycle(schedule):
    cycle = float(schedule.meta.get("cycle_time_s") or DEFAULT_CYCLE_S)
    if not cycle > 0:
        raise PisoError(f"atca-mosaic: cycle_time_s must be positive, not {cycle!r}")
    return cycle


def fields(schedule, mosname="piso"):
    """Targets as (name, dra_deg, ddec_deg, n_cycles, drive_s) and the reference (ra, dec) in degrees."""
    check_schedule(schedule, "atca-mosaic", telescopes=("atca",))
    cycle = _cycle(schedule)
    is_target = np.array([k == "target" for k in kinds(schedule)])
    targets = schedule[is_target]
    if len(targets) == 0:
        raise PisoError("atca-mosaic: the schedule has no targets")
    if len(targets) > MAX_FIELDS:
        raise PisoError(f"atca-mosaic: {len(targets)} targets; a mosaic file holds at most {MAX_FIELDS}")
    base = field_base(mosname, len(targets))
    names = [f"{base}_{i + 1}" for i in range(len(targets))]
    ra, dec = np.asarray(targets["ra_deg"], float), np.asarray(targets["dec_deg"], float)
    ref = (ra[0] % 360, dec[0])
    dra = (ra - ref[0] + 180) % 360 - 180
    ddec = dec - ref[1]
    drive = drive_times(targets)
    # a field that follows a calibrator scan: the drive from that calibrator (the plan's slew)
    rows_t = np.flatnonzero(is_target)
    slew = optional(schedule, "slew_s")
    for j, r in enumerate(rows_t):
        if r == 0 or not is_target[r - 1]:
            drive[j] = float(slew[r] or 0.0)
    ncyc = [max(1, math.ceil((float(t) + d) / cycle - 1e-9)) for t, d in zip(targets["exposure_s"], drive)]
    return list(zip(names, dra, ddec, ncyc, drive)), ref


def render(schedule, mosname="piso"):
    """The ``.mos`` text of ``schedule``; ``mosname`` is the file stem for the schedule scan."""
    rows, (ra0, dec0) = fields(schedule, mosname)
    cycle = _cycle(schedule)
    lines = [
        "# ATCA mosaic file (caobs). One line per pointing: d(RA) d(DEC) INT $FIELD",
        '# d(RA) = RA offset in "degrees of polar rotation" from the schedule scan\'s RA/Dec '
        "(d(RA)=+15 -> +1h at any dec);",
        f"# d(DEC) in degrees; INT = integration cycles per pointing ({cycle:g} s cycle, rounded up, "
        "including the drive from the previous field: caobs blanks data while driving); "
        "$ = observe in listed order; field names NAME_n (MIRIAD uvsplit), <= 9 chars.",
        f"# File name must be all lowercase and end in .mos; schedule scan: Source={mosname}, "
        f"ScanType=Mosaic, RA={format_ra(ra0, 2)}, Dec={format_dec(dec0, 1, plus=False)}.",
        f"# Reference position: {format_ra(ra0, 3)} {format_dec(dec0, 2)} (J2000)"
        f" = {ra0:.8f} {dec0:+.8f} deg; drive time in all {sum(r[4] for r in rows):.0f} s",
    ]
    lines += [f"{dra:11.6f} {ddec:11.6f} {n:5d}  ${name}" for name, dra, ddec, n, _ in rows]
    return "\n".join(lines) + "\n"


def mosaic_schedule(schedule, mosname):
    """The ``.sch`` of the block with the targets as Mosaic scans of ``mosname``.mos."""
    rows, (ra0, dec0) = fields(schedule, mosname)
    cycle = _cycle(schedule)
    full = atca_scans(schedule)
    kind = kinds(schedule)
    out, k = [], 0
    for scan, kd in zip(full, kind):
        if kd != "target":
            out.append(scan)
            continue
        n = rows[k][3]
        k += 1
        if out and out[-1]["ScanType"] == "Mosaic":
            out[-1]["_cycles"] += n
        else:
            m = dict(scan, Source=mosname[:MAX_NAME], RA=format_ra(ra0, 2),
                     Dec=format_dec(dec0, 1, plus=False), ScanType="Mosaic", CalCode="",
                     Comment=f"{scan['Comment'].split(' plan start')[0].rsplit(' ', 1)[0]} mosaic".strip())
            m["_cycles"] = n
            out.append(m)
    for scan in out:
        if "_cycles" in scan:
            scan["ScanLength"] = hms_duration(int(round(scan.pop("_cycles") * cycle)))
    return render_scans(out)


def write(schedule, path, *, force=False):
    """Write the mosaic file to ``path`` (lowercase, ``.mos``) and its ``.sch``; returns the paths."""
    return write_files(files(schedule, path), force=force)


def files_paths(path):
    """The ``.mos`` and the ``.sch`` beside it (the name is checked)."""
    check_path(path)
    return Path(path), Path(path).with_suffix(".sch")


def files(schedule, path):
    """``{path: text}`` of the mosaic file and the ``.sch`` beside it (the name is checked first)."""
    check_path(path)
    path = Path(path)
    stem = path.stem
    return {path: render(schedule, mosname=stem), path.with_suffix(".sch"): mosaic_schedule(schedule, stem)}
