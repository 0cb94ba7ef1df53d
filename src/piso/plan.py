"""A plan: the chosen pointings, the galaxies each reaches, and a summary.

File contract (other tools read it; keep these names):

``-o plan.json``
    ``{"summary": {...}, "pointings": [...]}``; each pointing has ``ra_deg``,
    ``dec_deg``, ``exposure_s``, ``probability`` and ``galaxies``, a list of
    ``{id, ra_deg, dec_deg, distance_mpc, offset_arcmin, beam_response,
    probability, time_needed_s}``.
``-o plan.ecsv``
    The pointings as an astropy table with units; the summary and the galaxies
    (column-wise, with the pointing each belongs to) in its metadata.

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

__all__ = ["Plan", "Pointing", "GALAXY_FIELDS"]

GALAXY_FIELDS = ("id", "ra_deg", "dec_deg", "distance_mpc", "offset_arcmin",
                 "beam_response", "probability", "time_needed_s")
_UNITS = {"ra_deg": u.deg, "dec_deg": u.deg, "exposure_s": u.s, "cumulative_time_s": u.s,
          "distance_mpc": u.Mpc, "offset_arcmin": u.arcmin, "time_needed_s": u.s,
          "slew_deg": u.deg, "slew_s": u.s, "az_start_deg": u.deg, "el_start_deg": u.deg,
          "az_end_deg": u.deg, "el_end_deg": u.deg, "lst_start_h": u.hourangle}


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
    """Further per-pointing values (scheduling adds times, az/el and slews)."""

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
    """Pointings in the order they were chosen (or, once scheduled, observed), with a summary."""

    pointings: list
    """List of :class:`Pointing`."""
    summary: dict
    """Method, budget, time used, probability, counts, settings and inputs (plain JSON values)."""

    @property
    def method(self):
        return self.summary.get("method")

    @property
    def time_used_s(self):
        return float(sum(p.exposure_s for p in self.pointings))

    @property
    def probability(self):
        return float(sum(p.probability for p in self.pointings))

    @property
    def n_galaxies(self):
        return int(sum(p.n_galaxies for p in self.pointings))

    def galaxies_table(self):
        """One row per claimed galaxy, with the pointing that claims it."""
        cols = {k: [] for k in ("pointing",) + GALAXY_FIELDS}
        for p in self.pointings:
            cols["pointing"] += [p.name] * p.n_galaxies
            for k in GALAXY_FIELDS:
                cols[k] += list(p.galaxies[k])
        t = Table({k: np.asarray(v) if v else np.array([], dtype=str if k in ("pointing", "id") else float)
                   for k, v in cols.items()})
        for k, unit in _UNITS.items():
            if k in t.colnames:
                t[k].unit = unit
        return t

    def to_table(self):
        """Pointings as an astropy Table with units; the summary in ``meta``."""
        t = Table()
        t["name"] = [p.name for p in self.pointings]
        for k in ("ra_deg", "dec_deg", "exposure_s", "probability", "beam_probability"):
            t[k] = np.array([getattr(p, k) for p in self.pointings], dtype=float)
        t["n_galaxies"] = np.array([p.n_galaxies for p in self.pointings], dtype=int)
        t["cumulative_time_s"] = np.cumsum(t["exposure_s"]) if len(t) else np.array([], float)
        t["cumulative_probability"] = np.cumsum(t["probability"]) if len(t) else np.array([], float)
        extra_keys = []
        for p in self.pointings:
            extra_keys += [k for k in p.extra if k not in extra_keys]
        for k in extra_keys:
            t[k] = [p.extra.get(k) for p in self.pointings]
        t["galaxy_ids"] = [" ".join(map(str, p.galaxies["id"])) for p in self.pointings]
        for k, unit in _UNITS.items():
            if k in t.colnames and t[k].dtype.kind == "f":
                t[k].unit = unit
        t.meta["summary"] = to_plain(self.summary)
        return t

    def to_json(self):
        doc = {"summary": self.summary, "pointings": [p.to_dict() for p in self.pointings]}
        return json.dumps(to_plain(doc), indent=1, allow_nan=False) + "\n"

    def to_ecsv(self):
        import io

        t = self.to_table()
        g = self.galaxies_table()
        t.meta["galaxies"] = {k: to_plain(np.asarray(g[k])) for k in g.colnames}
        out = io.StringIO()
        t.write(out, format="ascii.ecsv")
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
        """Read a plan written by :meth:`write`."""
        path = Path(path)
        if not path.is_file():
            raise PisoError(f"{path}: no such plan file")
        try:
            if path.suffix.lower() == ".json":
                doc = json.loads(path.read_text())
                return cls(pointings=[Pointing.from_dict(p) for p in doc["pointings"]],
                           summary=doc["summary"])
            if path.suffix.lower() == ".ecsv":
                return cls._from_ecsv(Table.read(path, format="ascii.ecsv"))
        except (KeyError, ValueError, TypeError) as exc:
            raise PisoError(f"{path}: not a piso plan ({exc})") from None
        raise PisoError(f"{path}: plan files are .json or .ecsv")

    @classmethod
    def _from_ecsv(cls, t):
        gal = t.meta.get("galaxies", {})
        owner = np.asarray(gal.get("pointing", []), dtype=str)
        core = {"name", "ra_deg", "dec_deg", "exposure_s", "probability", "beam_probability",
                "n_galaxies", "cumulative_time_s", "cumulative_probability", "galaxy_ids"}
        pointings = []
        for row in t:
            sel = owner == str(row["name"])
            galaxies = {k: np.asarray(gal[k])[sel] if k in gal else np.array([]) for k in GALAXY_FIELDS}
            galaxies["id"] = galaxies["id"].astype(str)
            extra = {k: to_plain(row[k]) for k in t.colnames if k not in core}
            pointings.append(Pointing(
                name=str(row["name"]), ra_deg=float(row["ra_deg"]), dec_deg=float(row["dec_deg"]),
                exposure_s=float(row["exposure_s"]), probability=float(row["probability"]),
                beam_probability=float(row["beam_probability"]), galaxies=galaxies, extra=extra))
        return cls(pointings=pointings, summary=dict(t.meta["summary"]))
