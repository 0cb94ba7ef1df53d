"""Catalogs for the simulation study (paper §5.1.2) and the simulated hosts.

``synthetic:n50`` (the default) is the paper's "roughly complete" catalog: a
constant number density n_gal,50 equal to that of the complete catalog within
50 Mpc (the 50MGC: 14,881 galaxies within 50 Mpc, n_gal,50 = 0.0284 Mpc^-3),
between 40 and 300 Mpc, stellar masses drawn (with replacement) from the 50MGC
masses. The catalog is a Poisson process, so for each event only the part that
matters is drawn: the galaxies inside the event's ``catalog_level`` (default
99.9 %) credible volume, which also fixes the probability normalisation to within
0.1 %. It is seeded per event (base seed + coinc id), so every run, and every
worker, draws the same galaxies.

The host: conditioning a Poisson catalog on holding the source's galaxy adds
one galaxy at the source position (Palm distribution), with its weight drawn
from the weight-biased distribution (a host is drawn "by weight"). So the true
host is that added galaxy (id ``HOST``), and "host found" is whether a plan
claims it. For a real catalog the population must be drawn from its galaxies
(:func:`piso.study.population.draw_population` with ``hosts``); the host is then
the catalog galaxy at the injected position.
"""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import PisoError

__all__ = ["HOST_ID", "CatalogSpec", "event_catalog", "n_gal_50", "parse_catalog_spec"]

HOST_ID = "HOST"


@lru_cache(maxsize=4)
def _reference(path=None):
    import logging
    import warnings

    from ..catalogs import read_catalog
    from ..pipeline import example_paths

    logger = logging.getLogger("piso")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return read_catalog(path or example_paths()[1])
    finally:
        logger.setLevel(level)


def n_gal_50(catalog=None, radius_mpc=50.0):
    """Number density (Mpc^-3) and count of galaxies within ``radius_mpc`` in ``catalog`` (default 50MGC)."""
    cat = _reference() if catalog is None else catalog
    n = int(np.sum(cat.distance_mpc <= radius_mpc))
    return n / (4 / 3 * np.pi * radius_mpc**3), n


@dataclass(frozen=True)
class CatalogSpec:
    """Which catalog each event is planned with."""

    kind: str = "synthetic"
    """``synthetic`` or ``file``."""
    density: float | None = None
    """Galaxies per Mpc^3 (synthetic; None: n_gal,50)."""
    distance_range: tuple = (40.0, 300.0)
    level: float = 0.999
    """Credible volume in which the synthetic galaxies of an event are drawn."""
    path: str | None = None
    """Catalog file (kind ``file``)."""
    seed: int = 0
    host: bool = True
    """Add the source's host galaxy (``synthetic:n50:nohost`` leaves it out, as in the paper)."""

    @property
    def label(self):
        if self.kind == "file":
            return f"file:{self.path}"
        dens = "n50" if self.density is None else f"density={self.density:g}"
        lo, hi = self.distance_range
        return f"synthetic:{dens}:{lo:g}-{hi:g}Mpc" + ("" if self.host else ":nohost")

    def density_value(self):
        return n_gal_50()[0] if self.density is None else float(self.density)


def parse_catalog_spec(text, seed=0):
    """``synthetic:n50``, ``synthetic:density=0.01``, ``synthetic:n50:dmin=40:dmax=300``, or a file path."""
    text = str(text)
    if not text.startswith("synthetic"):
        from pathlib import Path

        if not Path(text).exists():
            raise PisoError(f"--catalog {text}: no such file (or use synthetic:n50)")
        return CatalogSpec(kind="file", path=text, seed=seed)
    density, lo, hi, level, host = None, 40.0, 300.0, 0.999, True
    for part in text.split(":")[1:]:
        key, _, val = part.partition("=")
        try:
            if key == "n50" and not val:
                density = None
            elif key == "density":
                density = float(val)
            elif key == "dmin":
                lo = float(val)
            elif key == "dmax":
                hi = float(val)
            elif key == "nohost" and not val:
                host = False
            elif key == "level":
                level = float(val)
            else:
                raise ValueError(part)
        except ValueError:
            raise PisoError(f"--catalog {text}: cannot read {part!r} (synthetic:n50, "
                            "synthetic:density=0.01, dmin=40, dmax=300, level=0.999, nohost)") from None
    if not 0 <= lo < hi or (density is not None and density <= 0) or not 0 < level < 1:
        raise PisoError(f"--catalog {text}: need density > 0, 0 <= dmin < dmax, 0 < level < 1")
    return CatalogSpec(kind="synthetic", density=density, distance_range=(lo, hi), level=level,
                       seed=seed, host=host)


@lru_cache(maxsize=2)
def _file_catalog(path):
    from ..catalogs import read_catalog

    return read_catalog(path)


def _host_mass(rng, pool):
    """A mass drawn from ``pool`` with probability proportional to mass (a host drawn by weight)."""
    return float(rng.choice(pool, p=pool / pool.sum()))


def event_catalog(spec: CatalogSpec, localization, truth, event_key):
    """The galaxies an event is planned with, and the row of its host (or None).

    Parameters
    ----------
    spec : CatalogSpec
    localization : piso.localization.Localization
    truth : dict
        ``ra_deg``, ``dec_deg``, ``distance_mpc`` of the source (and ``host_id``
        for a real catalog, if known).
    event_key : int
        Makes the per-event seed (with ``spec.seed``).
    """
    from ..catalogs import GalaxyCatalog, uniform_in_volume

    if spec.kind == "file":
        cat = _file_catalog(spec.path)
        host = None
        if truth.get("host_id") not in (None, ""):
            hit = np.flatnonzero(cat.id == str(truth["host_id"]))
            host = int(hit[0]) if hit.size else None
        else:
            from ..slew import great_circle_deg

            sep = great_circle_deg(cat.ra_deg, cat.dec_deg, truth["ra_deg"], truth["dec_deg"])
            close = np.flatnonzero((sep < 1 / 3600) &
                                   (np.abs(cat.distance_mpc - truth["distance_mpc"]) < 0.5))
            host = int(close[0]) if close.size else None
        return cat, host
    rng = np.random.default_rng(np.random.SeedSequence([int(spec.seed), int(event_key)]))
    ref = _reference()
    pool = ref.mass_msun[np.isfinite(ref.mass_msun) & (ref.mass_msun > 0)]
    # Some maps lack distance information in a few cells (a 99.88 % 3D map cannot give a
    # 99.9 % volume): fall back to the largest level that exists.
    for level in (spec.level, 0.998, 0.995, 0.99, 0.98, 0.95):
        if level > spec.level:
            continue
        try:
            volume = float(localization.credible_volume(level).to_value("Mpc3"))
            break
        except PisoError:
            continue
    else:
        raise PisoError(f"{localization.path}: no {spec.level:.1%} credible volume for the catalog")
    n = int(rng.poisson(spec.density_value() * volume))
    lo, hi = spec.distance_range
    parts = []
    if n > 0:
        cat = uniform_in_volume(localization, n, level=level, seed=rng, mass_from=ref,
                                name="synthetic-n50")
        keep = (cat.distance_mpc >= lo) & (cat.distance_mpc <= hi)
        parts.append(cat.select(keep))
    if not spec.host:
        if parts:
            return parts[0], None
        empty = np.zeros(0)
        return GalaxyCatalog(id=np.zeros(0, str), ra_deg=empty, dec_deg=empty, distance_mpc=empty,
                             mag_b=empty, mag_k=empty, mass_msun=empty, sfr_msun_yr=empty,
                             source=spec.label, name="synthetic-n50"), None
    nan = np.array([np.nan])
    host = GalaxyCatalog(id=[HOST_ID], ra_deg=[truth["ra_deg"]], dec_deg=[truth["dec_deg"]],
                         distance_mpc=[truth["distance_mpc"]], mag_b=nan, mag_k=nan,
                         mass_msun=[_host_mass(rng, pool)], sfr_msun_yr=nan, name="host")
    parts.append(host)
    cols = ("ra_deg", "dec_deg", "distance_mpc", "mag_b", "mag_k", "mass_msun", "sfr_msun_yr")
    merged = GalaxyCatalog(
        id=np.concatenate([p.id for p in parts]),
        **{c: np.concatenate([getattr(p, c) for p in parts]) for c in cols},
        source=f"{spec.label} (seed {spec.seed}, event {event_key}, {level:.1%} volume) + host",
        name="synthetic-n50")
    return merged, len(merged) - 1
