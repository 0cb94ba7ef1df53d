"""Write a PISO schedule in the form each telescope's tools take.

========================  ===========================================  ======================
``fmt``                   what                                         files
========================  ===========================================  ======================
``vla-opt``               VLA OPT/SCT source-list import text          ``path``
``meerkat-astrokat``      astrokat observation YAML + katpoint CSV     ``path``, ``.csv``
``atca-sched``            CABB ``.sch`` schedule (Dwell scans)         ``path``
``atca-mosaic``           caobs ``.mos`` mosaic of the targets         ``path``
``csv``, ``json``,        the schedule table as it is                  ``path``
``ecsv``
========================  ===========================================  ======================

The schedule is an `~astropy.table.Table` in observing order, one row per scan, with columns
``name``, ``ra_deg``, ``dec_deg`` (ICRS), ``kind`` (target, phase, flux or bandpass) and
``exposure_s`` (time on source), and optionally ``start_utc``, ``stop_utc`` (ISO 8601),
``slew_s``, ``lst_start`` (hours), ``probability``, ``n_galaxies``. ``meta`` holds
``telescope``, ``band``, ``event``, ``start_utc`` and optionally ``frequency_mhz``,
``project``, ``observer`` (and the exporter-specific keys named in each module).
See :func:`example_schedule`.

Files are never overwritten unless ``force=True``, and are written atomically (a temporary
file in the same folder, then ``os.replace``).
"""

import re
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np
from astropy.table import Table

from ..errors import PisoError
from . import atca, atca_mosaic, meerkat, tables, vla
from ..fileio import write_files
from ._common import gmst_hours

__all__ = ["FORMATS", "export_schedule", "render_schedule", "example_schedule", "schedule_table",
           "export_paths", "check_distinct_paths", "event_name", "distinct_names"]

FORMATS = frozenset({"vla-opt", "meerkat-astrokat", "atca-sched", "atca-mosaic", "csv", "json", "ecsv"})


def export_schedule(schedule, fmt, path, *, force=False):
    """Write ``schedule`` to ``path`` in format ``fmt``.

    Parameters
    ----------
    schedule : `~astropy.table.Table`
        The schedule, one row per scan in observing order (see the module docstring).
    fmt : str
        One of :data:`FORMATS`.
    path : str or `~pathlib.Path`
        Output file. ``meerkat-astrokat`` also writes the catalogue at ``path`` with a
        ``.csv`` suffix; ``atca-mosaic`` needs a lowercase name ending in ``.mos``.
    force : bool
        Overwrite existing files.

    Returns
    -------
    list of `~pathlib.Path`
        The files written.

    Raises
    ------
    PisoError
        Unknown format, an existing file without ``force``, or a schedule the format
        cannot express (missing columns, wrong telescope, bad mosaic name...).
    """
    return write_files(render_schedule(schedule, fmt, path), force=force)


def export_paths(fmt, path):
    """The files format ``fmt`` writes for ``path`` (checked before anything is planned).

    Raises
    ------
    PisoError
        Unknown format, or a path the format refuses (a ``.csv`` for ``meerkat-astrokat``, a
        mosaic name that is not lowercase ``.mos``).
    """
    path = Path(path)
    if fmt == "meerkat-astrokat":
        return list(meerkat.paths(path))
    if fmt == "atca-mosaic":
        return list(atca_mosaic.files_paths(path))
    if fmt not in FORMATS:
        raise PisoError(f"unknown export format {fmt!r}; choose one of: {', '.join(sorted(FORMATS))}")
    return [path]


def check_distinct_paths(outputs):
    """All files of one run, after checking that no two outputs land on the same path.

    Parameters
    ----------
    outputs : list of (str, list of Path)
        What asks for the files (e.g. ``"--export csv x.csv"``) and the files it writes.

    Raises
    ------
    PisoError
        Two outputs (or one output's two files) on one path; nothing has been written.
    """
    import os

    seen, out = {}, []
    for what, files in outputs:
        for f in files:
            key = os.path.normcase(os.path.abspath(f))
            if key in seen:
                other = seen[key]
                raise PisoError(f"{f}: {other} and {what} would both write this file; give them different names"
                                if other != what else f"{f}: {what} would write this file twice")
            seen[key] = what
            out.append(Path(f))
    return out


_SUPEREVENT = re.compile(r"(?<![A-Za-z0-9])(M?S\d{6})([a-z]+)")
_GW = re.compile(r"(?<![A-Za-z0-9])(GW\d{6}(?:_\d{6})?)(?![0-9])")
_PIPELINE_WORDS = ("bayestar", "lalinference", "bilby", "olib", "cwb", "mly", "skymap", "initial", "update",
                   "preliminary", "retraction", "multiorder", "publication", "posterior", "combined", "gstlal",
                   "pycbc", "mbta", "spiir", "fits")


def _superevent_in(text):
    text = str(text or "")
    m = _GW.search(text)
    if m:
        return m.group(1)
    for m in _SUPEREVENT.finditer(text):
        letters = m.group(2)
        for word in _PIPELINE_WORDS:
            if word in letters:
                letters = letters[:letters.index(word)]
        if 1 <= len(letters) <= 3:
            return m.group(1) + letters
    return None


def event_name(skymap, meta=None):
    """The event's name: the superevent id (``S230518h``, ``MS181101ab``, ``GW170817``) in the
    sky map's file name, else in its header (``OBJECT``), else the header's id, else the file stem."""
    meta = meta or {}
    objid = str(meta.get("objid", "") or "").strip()
    name = Path(str(skymap)).name
    return (_superevent_in(name) or _superevent_in(objid) or objid
            or name.split(".")[0])


def render_schedule(schedule, fmt, path):
    """The files ``export_schedule`` would write, as ``{path: text}``, without writing them.

    Raises
    ------
    PisoError
        As :func:`export_schedule`, except for existing files.
    """
    path = Path(path)
    if str(schedule.meta.get("method", "")).lower() == "ranked":
        schedule = distinct_names(schedule)
    if fmt == "vla-opt":
        return vla.files(schedule, path)
    if fmt == "meerkat-astrokat":
        return meerkat.files(schedule, path)
    if fmt == "atca-sched":
        return atca.files(schedule, path)
    if fmt == "atca-mosaic":
        return atca_mosaic.files(schedule, path)
    if fmt in tables.RENDER:
        return tables.files(schedule, path, fmt)
    raise PisoError(f"unknown export format {fmt!r}; choose one of: {', '.join(sorted(FORMATS))}")


# Site longitudes (deg E) for the example's LSTs (FACTS section 0).
_LONGITUDE = {"vla": -107.61828, "meerkat": 21.44389, "atca": 149.55014, "ugmrt": 74.0499}
_BAND = {"vla": ("S", 3000.0), "meerkat": ("L", 1284.0), "atca": ("16cm", 2100.0), "ugmrt": ("band5", 1260.0)}


def distinct_names(schedule, prefix="R"):
    """A copy of a ranked plan's schedule whose targets are ``R001``... (the PISO plan's are
    ``P001``...), so that the two plans of ``--method both`` never share a target name."""
    out = schedule.copy()
    names = [str(n) for n in out["name"]]
    kinds_ = [str(k) for k in out["kind"]]
    new = [prefix + n[1:] if k == "target" and re.fullmatch(r"P\d+", n) else n for n, k in zip(names, kinds_)]
    out.replace_column("name", new)
    return out


def example_schedule(telescope="vla", *, scheduled=True):
    """A small schedule near the S250101a example: a flux calibrator, then targets between visits
    to a phase calibrator.

    Parameters
    ----------
    telescope : {'vla', 'meerkat', 'atca', 'ugmrt'}
    scheduled : bool
        Include ``start_utc``, ``stop_utc``, ``slew_s`` and ``lst_start`` (60 s slews).

    Returns
    -------
    `~astropy.table.Table`
    """
    if telescope not in _LONGITUDE:
        raise PisoError(f"example_schedule: unknown telescope {telescope!r}")
    if telescope == "vla":
        flux = ("J1331+3030", 202.784533, 30.509156, "flux", 420.0)  # 3C286
    else:
        flux = ("J1939-6342", 294.854275, -63.712675, "flux", 300.0)  # PKS 1934-638
    phase = ("J1311-2216", 197.619417, -22.271611, "phase", 90.0)
    targets = [
        ("P001", 197.448775, -23.383831, 600.0, 0.021, 3),
        ("P002", 197.760417, -23.670000, 480.0, 0.015, 2),
        ("P003", 196.388000, -24.045917, 720.0, 0.012, 1),
        ("P004", 197.102500, -22.901200, 300.0, 0.008, 4),
    ]
    rows = [flux + (None, None), phase + (None, None)]
    rows += [(n, ra, dec, "target", t, p, g) for n, ra, dec, t, p, g in targets[:2]]
    rows.append(phase + (None, None))
    rows += [(n, ra, dec, "target", t, p, g) for n, ra, dec, t, p, g in targets[2:]]
    rows.append(phase + (None, None))

    band, freq = _BAND[telescope]
    t0 = datetime(2025, 1, 2, 1, 0, 0, tzinfo=timezone.utc)
    table = Table(
        rows=[r[:5] for r in rows], names=("name", "ra_deg", "dec_deg", "kind", "exposure_s"),
        dtype=(str, float, float, str, float),
    )  # fmt: skip
    table["probability"] = [r[5] if r[5] is not None else 0.0 for r in rows]
    table["n_galaxies"] = [r[6] if r[6] is not None else 0 for r in rows]
    table.meta.update(
        telescope=telescope, band=band, frequency_mhz=freq, event="S250101a",
        start_utc=t0.isoformat(timespec="seconds").replace("+00:00", ""), project="PISO-TEST",
        observer="piso",
    )  # fmt: skip
    if scheduled:
        start, stop, slew, lst = [], [], [], []
        t = t0
        for row in table:
            slew.append(60.0)
            t = t + timedelta(seconds=60)
            start.append(t.isoformat(timespec="seconds").replace("+00:00", ""))
            lst.append((gmst_hours(t) + _LONGITUDE[telescope] / 15) % 24)
            t = t + timedelta(seconds=float(row["exposure_s"]))
            stop.append(t.isoformat(timespec="seconds").replace("+00:00", ""))
        table["slew_s"], table["start_utc"], table["stop_utc"], table["lst_start"] = slew, start, stop, lst
    return table


def schedule_table(plan):
    """The schedule table the exporters take, from a :class:`~piso.plan.Plan`: its scans.

    One row per scan in observing order (:meth:`piso.plan.Plan.scans_table`: ``name``,
    ``kind``, ``pointing``, ``ra_deg``, ``dec_deg``, ``exposure_s``, ``start_utc``,
    ``stop_utc``, ``slew_s``, ``lst_start``, ``probability``, ``n_galaxies``, calibrator
    details...). A scheduled plan carries times, slews and LSTs; an unscheduled plan gives
    one row per pointing without them (only the tabular formats accept it).
    """
    table = plan.scans_table()
    for k in table.colnames:  # the exporters take plain columns (units: see piso.plan.UNITS)
        table[k].unit = None
    if not plan.scheduled:
        for k in ("start_utc", "stop_utc", "slew_s", "lst_start", "slew_deg", "wait_s", "setup_s",
                  "az_start_deg", "el_start_deg", "az_end_deg", "el_end_deg"):
            if k in table.colnames:
                table.remove_column(k)
    s = plan.summary
    table.meta.update({
        "telescope": s.get("telescope", ""), "band": s.get("band", ""), "event": s.get("event", ""),
        "method": s.get("method", ""),
    })
    if s.get("start_utc"):
        table.meta["start_utc"] = s["start_utc"]
    # The phase-calibrator visits are in the table already, scan by scan: no astrokat `cadence`
    # (a cadence would make astrokat add visits of its own; set meta["cadence_s"] to get that form).
    freq = s.get("settings", {}).get("frequency_ghz")
    if freq:
        table.meta["frequency_mhz"] = float(freq) * 1000.0
    return table
