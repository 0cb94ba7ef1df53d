"""A plan: the chosen pointings, the galaxies each reaches, the scans of its block, a summary.

File contract (``-o plan.json|.ecsv`` and ``--export json|ecsv`` write the same; ``piso plot``
and :meth:`Plan.read` read both; keep these names)
----------------------------------------------------------------------------------------
* **pointings** -- one row per pointing: ``name`` (its id, ``P001``...), ``ra_deg``,
  ``dec_deg``, ``exposure_s`` (total over its scans), ``probability``,
  ``beam_probability``, ``n_galaxies``, ``n_scans``; the **galaxies** once per pointing:
  ``{id, ra_deg, dec_deg, distance_mpc, offset_arcmin, beam_response, probability,
  time_needed_s}``.
* **scans** -- one row per scan in observing order (:data:`piso.observing.scans.SCAN_FIELDS`):
  ``name`` (pointing id or calibrator name), ``kind`` (target, phase, flux, bandpass;
  always set), ``pointing``, ``part``/``n_parts``, ``ra_deg``, ``dec_deg``, ``exposure_s``,
  ``start_utc``/``stop_utc``, ``slew_s``, ``slew_deg``, ``wait_s``, ``setup_s``, az/el at
  start and end, ``lst_start``, calibrator details. An unscheduled plan has one scan per
  pointing without times.
* **summary** -- ``n_pointings``, ``n_scans``, ``n_calibrator_scans``, ``n_galaxies``,
  ``probability`` and ``time_used_s`` always agree with the tables (:meth:`Plan.recount`).

``.json``: ``{"format": "piso-plan/2", "units": {...}, "summary": {...}, "pointings":
[{..., "galaxies": [...]}], "scans": [...]}``; the unit of every quantity field is in
``units``. ``.ecsv``: the scans table with units on its columns (start/stop as astropy
``Time`` columns); ``meta`` holds ``format``, ``summary``, ``units`` and the pointings and
galaxies column-wise. Files of version 1 (``pointings`` one row per scan, no ``scans``)
are still read: their rows become the scans and are merged by name into pointings.

Probabilities are galaxy-weighted probabilities normalised over the catalog
galaxies of the whole map, so a plan's total is a share of 1.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import astropy.units as u
import numpy as np
from astropy.table import Table

from .errors import PisoError
from .fileio import to_plain, write_files
from .observing.scans import SCAN_FIELDS, SCAN_UNITS, Scan

__all__ = ["Plan", "Pointing", "Scan", "GALAXY_FIELDS", "UNITS", "FORMAT"]

GALAXY_FIELDS = ("id", "ra_deg", "dec_deg", "distance_mpc", "offset_arcmin",
                 "beam_response", "probability", "time_needed_s")
FORMAT = "piso-plan/2"
POINTING_FIELDS = ("name", "ra_deg", "dec_deg", "exposure_s", "probability", "beam_probability",
                   "n_galaxies", "n_scans")
_UNITS = {"ra_deg": "deg", "dec_deg": "deg", "exposure_s": "s", "distance_mpc": "Mpc",
          "offset_arcmin": "arcmin", "time_needed_s": "s", "beam_response": "", "probability": "",
          "beam_probability": ""}
UNITS = {**_UNITS, **SCAN_UNITS}
"""Unit of every quantity field of the plan files (pointings, galaxies, scans)."""


@dataclass
class Pointing:
    """One beam: where, for how long, and the galaxies it reaches to the luminosity limit."""

    name: str
    """Label, e.g. ``P001``."""
    ra_deg: float
    dec_deg: float
    exposure_s: float
    """Time on source."""
    probability: float
    """Sum of the claimed galaxies' probabilities."""
    beam_probability: float
    """The paper's beam probability: the claimed galaxies' probabilities weighted by the beam response."""
    galaxies: dict
    """Column-wise arrays, keys :data:`GALAXY_FIELDS`."""
    extra: dict = field(default_factory=dict)
    """Further per-pointing values (e.g. ``set_utc``, ``phase_calibrator`` once scheduled)."""

    @property
    def n_galaxies(self):
        return len(self.galaxies["id"])

    def to_dict(self):
        doc = {"name": self.name, "ra_deg": self.ra_deg, "dec_deg": self.dec_deg,
               "exposure_s": self.exposure_s, "probability": self.probability,
               "beam_probability": self.beam_probability, "n_galaxies": self.n_galaxies}
        doc.update(self.extra)
        n = self.n_galaxies
        doc["galaxies"] = [{k: self.galaxies[k][i] for k in GALAXY_FIELDS} for i in range(n)]
        return to_plain(doc)

    @classmethod
    def from_dict(cls, doc):
        doc = dict(doc)
        rows = doc.pop("galaxies", [])
        galaxies = {k: np.array([r[k] for r in rows]) if rows else np.array([]) for k in GALAXY_FIELDS}
        galaxies["id"] = galaxies["id"].astype(str)
        doc.pop("n_galaxies", None)
        core = {k: doc.pop(k) for k in ("name", "ra_deg", "dec_deg", "exposure_s", "probability",
                                        "beam_probability")}
        return cls(galaxies=galaxies, extra=doc, **core)


@dataclass
class Plan:
    """Pointings (whole: every scan of each is in the block) and the scans of the block."""

    pointings: list
    """List of :class:`Pointing`, in the order of their first scan once scheduled (else chosen)."""
    summary: dict
    """Method, budget, time used, probability, counts, settings and inputs (plain JSON values)."""
    scans: list = field(default_factory=list)
    """List of :class:`~piso.observing.scans.Scan` in observing order (empty: not scheduled)."""

    @property
    def method(self):
        return self.summary.get("method")

    @property
    def scheduled(self):
        return bool(self.scans)

    @property
    def time_used_s(self):
        return float(sum(p.exposure_s for p in self.pointings))

    @property
    def probability(self):
        return float(sum(p.probability for p in self.pointings))

    @property
    def n_galaxies(self):
        return int(sum(p.n_galaxies for p in self.pointings))

    def timeline(self):
        """The scans; an unscheduled plan gives one untimed target scan per pointing."""
        if self.scans:
            return list(self.scans)
        return [Scan(name=p.name, kind="target", pointing=p.name, ra_deg=p.ra_deg, dec_deg=p.dec_deg,
                     exposure_s=p.exposure_s, probability=p.probability, n_galaxies=p.n_galaxies)
                for p in self.pointings]

    def recount(self):
        """Set the summary's counts from the tables (``n_pointings``, ``n_scans``,
        ``n_calibrator_scans``, ``n_galaxies``, ``probability``, ``time_used_s``)."""
        scans = self.timeline()
        self.summary.update(
            n_pointings=len(self.pointings), n_scans=len(scans),
            n_calibrator_scans=sum(1 for s in scans if s.kind != "target"),
            n_galaxies=self.n_galaxies, probability=self.probability, time_used_s=self.time_used_s)
        return self

    def galaxies_table(self):
        """One row per claimed galaxy, with the pointing that claims it."""
        cols = {k: [] for k in ("pointing",) + GALAXY_FIELDS}
        for p in self.pointings:
            cols["pointing"] += [p.name] * p.n_galaxies
            for k in GALAXY_FIELDS:
                cols[k] += list(p.galaxies[k])
        t = Table({k: np.asarray(v) if v else np.array([], dtype=str if k in ("pointing", "id") else float)
                   for k, v in cols.items()})
        for k in t.colnames:
            if UNITS.get(k):
                t[k].unit = u.Unit(UNITS[k])
        return t

    def _n_scans(self):
        counts = {}
        for s in self.timeline():
            if s.kind == "target":
                counts[s.pointing] = counts.get(s.pointing, 0) + 1
        return counts

    def pointings_table(self):
        """One row per pointing (units on the quantities); ``extra`` values as further columns."""
        t = Table()
        ns = self._n_scans()
        t["name"] = np.array([p.name for p in self.pointings], dtype=str)
        for k in ("ra_deg", "dec_deg", "exposure_s", "probability", "beam_probability"):
            t[k] = np.array([getattr(p, k) for p in self.pointings], dtype=float)
        t["n_galaxies"] = np.array([p.n_galaxies for p in self.pointings], dtype=int)
        t["n_scans"] = np.array([ns.get(p.name, 0) for p in self.pointings], dtype=int)
        keys = []
        for p in self.pointings:
            keys += [k for k in p.extra if k not in keys and k not in t.colnames]
        for k in keys:
            t[k] = [to_plain(p.extra.get(k)) for p in self.pointings]
        return _with_units(t)

    def scans_table(self):
        """One row per scan in observing order, units on the quantities, ``kind`` always set."""
        scans = self.timeline()
        t = Table()
        keys = list(SCAN_FIELDS)
        for s in scans:
            keys += [k for k in s.extra if k not in keys]
        for k in keys:
            vals = [to_plain(getattr(s, k) if k in SCAN_FIELDS else s.extra.get(k)) for s in scans]
            if k in ("name", "kind", "pointing", "start_utc", "stop_utc"):
                t[k] = np.array([str(v) for v in vals], dtype=str) if vals else np.array([], dtype=str)
            elif k in ("part", "n_parts", "n_galaxies"):
                t[k] = np.array(vals, dtype=int) if vals else np.array([], dtype=int)
            elif all(v is None or isinstance(v, (int, float)) for v in vals) and not all(
                    isinstance(v, bool) for v in vals if v is not None):
                t[k] = np.array([np.nan if v is None else v for v in vals], dtype=float)
            else:
                t[k] = [("" if v is None else v) for v in vals]
        return _with_units(t)

    # --- files
    def to_table(self):
        """The ECSV form: the scans table; summary, units, pointings and galaxies in ``meta``."""
        t = self.scans_table()
        if len(t) and t["start_utc"][0]:
            from astropy.time import Time

            for k in ("start_utc", "stop_utc"):
                t[k] = Time(list(t[k]), format="isot", scale="utc")
        p = self.pointings_table()
        g = self.galaxies_table()
        t.meta["format"] = FORMAT
        t.meta["summary"] = to_plain(self.summary)
        t.meta["units"] = {k: v for k, v in UNITS.items() if v}
        t.meta["pointings"] = {k: to_plain(np.asarray(p[k]).tolist() if p[k].dtype.kind != "O" else list(p[k]))
                               for k in p.colnames}
        t.meta["galaxies"] = {k: to_plain(np.asarray(g[k])) for k in g.colnames}
        return t

    def to_dict(self):
        return {"format": FORMAT, "units": {k: v for k, v in UNITS.items() if v}, "summary": self.summary,
                "pointings": [dict(p.to_dict(), n_scans=self._n_scans().get(p.name, 0)) for p in self.pointings],
                "scans": [s.to_dict() for s in self.timeline()]}

    def to_json(self):
        return json.dumps(to_plain(self.to_dict()), indent=1, allow_nan=False) + "\n"

    def to_ecsv(self):
        import io

        out = io.StringIO()
        self.to_table().write(out, format="ascii.ecsv")
        return out.getvalue()

    def write(self, path, *, force=False):
        """Write ``.json`` or ``.ecsv`` atomically; an existing file needs ``force``."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".json":
            text = self.to_json()
        elif suffix == ".ecsv":
            text = self.to_ecsv()
        else:
            raise PisoError(f"{path}: plan files are .json or .ecsv (use --export for telescope formats)")
        return write_files({path: text}, force=force)

    @classmethod
    def read(cls, path):
        """Read a plan written by :meth:`write` (or by ``--export json|ecsv``; version 1 files too)."""
        path = Path(path)
        if not path.is_file():
            raise PisoError(f"{path}: no such plan file")
        try:
            if path.suffix.lower() == ".json":
                return cls.from_dict(json.loads(path.read_text()))
            if path.suffix.lower() == ".ecsv":
                return cls._from_ecsv(Table.read(path, format="ascii.ecsv"))
        except (KeyError, ValueError, TypeError, AttributeError) as exc:
            raise PisoError(f"{path}: not a piso plan ({exc})") from None
        raise PisoError(f"{path}: plan files are .json or .ecsv")

    @classmethod
    def from_dict(cls, doc):
        summary = doc["summary"]
        if "scans" not in doc:  # version 1: one row per scan under "pointings"
            return cls._from_v1_rows([Pointing.from_dict(p) for p in doc["pointings"]], summary)
        pointings = [Pointing.from_dict({k: v for k, v in p.items() if k != "n_scans"}) for p in doc["pointings"]]
        scans = [_scan_from_dict(s) for s in doc["scans"]]
        if scans and not scans[0].start_utc:
            scans = []
        return cls(pointings=pointings, summary=summary, scans=scans)

    @classmethod
    def _from_v1_rows(cls, rows, summary):
        """Version 1 rows (one per scan, calibrators as rows): pointings merged by name, scans."""
        pointings, by_name, scans = [], {}, []
        timed = bool(rows) and bool(rows[0].extra.get("start_utc"))
        for r in rows:
            kind = r.extra.get("kind") or "target"
            if timed:
                e = dict(r.extra)
                d = {"name": r.name, "kind": kind, "ra_deg": r.ra_deg, "dec_deg": r.dec_deg,
                     "exposure_s": r.exposure_s, "pointing": r.name if kind == "target" else "",
                     "lst_start": e.pop("lst_start_h", float("nan"))}
                d.update(e)
                scans.append(_scan_from_dict(d))
            if kind != "target":
                continue
            if r.name in by_name:
                p = by_name[r.name]
                p.exposure_s += r.exposure_s
                p.probability += r.probability
                p.beam_probability += r.beam_probability
                if r.n_galaxies:
                    p.galaxies = r.galaxies
            else:
                by_name[r.name] = Pointing(name=r.name, ra_deg=r.ra_deg, dec_deg=r.dec_deg,
                                           exposure_s=r.exposure_s, probability=r.probability,
                                           beam_probability=r.beam_probability, galaxies=r.galaxies)
                pointings.append(by_name[r.name])
        return cls(pointings=pointings, summary=summary, scans=scans)

    @classmethod
    def _from_ecsv(cls, t):
        summary = dict(t.meta["summary"])
        if "pointings" not in t.meta or t.meta.get("format") != FORMAT:
            return cls._from_v1_ecsv(t, summary)
        gal = t.meta.get("galaxies", {})
        owner = np.asarray(gal.get("pointing", []), dtype=str)
        pm = t.meta["pointings"]
        pointings = []
        extra_keys = [k for k in pm if k not in POINTING_FIELDS]
        for i, name in enumerate(pm["name"]):
            sel = owner == str(name)
            galaxies = {k: np.asarray(gal[k])[sel] if k in gal else np.array([]) for k in GALAXY_FIELDS}
            galaxies["id"] = galaxies["id"].astype(str)
            pointings.append(Pointing(
                name=str(name), ra_deg=float(pm["ra_deg"][i]), dec_deg=float(pm["dec_deg"][i]),
                exposure_s=float(pm["exposure_s"][i]), probability=float(pm["probability"][i]),
                beam_probability=float(pm["beam_probability"][i]), galaxies=galaxies,
                extra={k: pm[k][i] for k in extra_keys}))
        scans = []
        for row in t:
            d = {}
            for k in t.colnames:
                v = row[k]
                if k in ("start_utc", "stop_utc") and hasattr(v, "isot"):
                    v = v.isot
                d[k] = to_plain(v.value if hasattr(v, "unit") and v.unit is not None else v)
            scans.append(_scan_from_dict(d))
        if scans and not scans[0].start_utc:
            scans = []
        return cls(pointings=pointings, summary=summary, scans=scans)

    @classmethod
    def _from_v1_ecsv(cls, t, summary):
        gal = t.meta.get("galaxies", {})
        owner = np.asarray(gal.get("pointing", []), dtype=str)
        core = {"name", "ra_deg", "dec_deg", "exposure_s", "probability", "beam_probability",
                "n_galaxies", "cumulative_time_s", "cumulative_probability", "galaxy_ids"}
        rows, seen = [], set()
        for row in t:
            name = str(row["name"])
            sel = owner == name
            if name in seen:  # galaxies of a split pointing: on its first row only
                sel = np.zeros(owner.size, bool)
            seen.add(name)
            galaxies = {k: np.asarray(gal[k])[sel] if k in gal else np.array([]) for k in GALAXY_FIELDS}
            galaxies["id"] = galaxies["id"].astype(str)
            extra = {k: to_plain(row[k]) for k in t.colnames if k not in core}
            rows.append(Pointing(
                name=name, ra_deg=float(row["ra_deg"]), dec_deg=float(row["dec_deg"]),
                exposure_s=float(row["exposure_s"]), probability=float(row["probability"]),
                beam_probability=float(row.get("beam_probability", 0.0) if hasattr(row, "get")
                                       else row["beam_probability"]), galaxies=galaxies, extra=extra))
        return cls._from_v1_rows(rows, summary)


def _scan_from_dict(d):
    d = dict(d)
    core = {k: d.pop(k) for k in SCAN_FIELDS if k in d}
    for k in ("name", "kind", "pointing", "start_utc", "stop_utc"):
        if k in core:
            core[k] = "" if core[k] is None else str(core[k])
    core["kind"] = core.get("kind") or "target"
    for k in ("part", "n_parts", "n_galaxies"):
        if k in core:
            core[k] = int(core[k])
    for k, v in list(core.items()):
        if k in SCAN_UNITS and SCAN_UNITS[k] != "" and v is None:
            core[k] = float("nan")
    return Scan(**core, extra={k: v for k, v in d.items() if v is not None and v != ""})


def _with_units(t):
    """``t`` with the unit of :data:`UNITS` on each of its float columns named there."""
    for k in t.colnames:
        if UNITS.get(k) and t[k].dtype.kind == "f":
            t[k].unit = u.Unit(UNITS[k])
    return t
