"""Synthetic galaxy catalogs: uniform in volume, isotropic on the sky.

For benchmarks and simulation studies; seeded and reproducible.
"""

import astropy.units as u
import numpy as np

from .model import GalaxyCatalog

__all__ = ["synthetic_catalog", "uniform_in_area", "uniform_in_volume"]

#: Log-normal stellar masses when no reference catalog is given:
#: log10(M*/Msun) ~ Normal(LOG_MASS_MEAN, LOG_MASS_SIGMA).
LOG_MASS_MEAN = 10.0
LOG_MASS_SIGMA = 0.5


def _value(x, unit):
    return u.Quantity(x, unit).to_value(unit)


def _cap(rng, n, center, radius_deg):
    """``n`` directions uniform within ``radius_deg`` of ``center`` (ra, dec in deg)."""
    ra0, dec0 = np.deg2rad(center)
    cos_theta = rng.uniform(np.cos(np.deg2rad(radius_deg)), 1.0, n)
    sin_theta = np.sqrt(1 - cos_theta**2)
    phi = rng.uniform(0, 2 * np.pi, n)
    # Orthonormal basis at the centre: radial, east, north.
    radial = np.array([np.cos(dec0) * np.cos(ra0), np.cos(dec0) * np.sin(ra0), np.sin(dec0)])
    east = np.array([-np.sin(ra0), np.cos(ra0), 0.0])
    north = np.cross(radial, east)
    v = (
        cos_theta[:, None] * radial
        + (sin_theta * np.cos(phi))[:, None] * east
        + (sin_theta * np.sin(phi))[:, None] * north
    )
    ra = np.rad2deg(np.arctan2(v[:, 1], v[:, 0])) % 360.0
    dec = np.rad2deg(np.arcsin(np.clip(v[:, 2], -1, 1)))
    return ra, dec


def _box(rng, n, ra_range, dec_range):
    """``n`` directions uniform in an RA/Dec box; RA may wrap (e.g. (350, 10))."""
    ra_lo, ra_hi = ra_range
    width = (ra_hi - ra_lo) % 360.0 or (360.0 if ra_hi != ra_lo else 0.0)
    ra = (ra_lo + rng.uniform(0, width, n)) % 360.0
    sin_lo, sin_hi = np.sin(np.deg2rad(dec_range))
    dec = np.rad2deg(np.arcsin(rng.uniform(sin_lo, sin_hi, n)))
    return ra, dec


def synthetic_catalog(
    n,
    *,
    center=None,
    radius_deg=None,
    ra_range=None,
    dec_range=None,
    distance_range=(10.0, 200.0),
    seed=None,
    mass_from=None,
    name="synthetic",
):
    """Random galaxies uniform in (Euclidean) volume, p(d) ~ d^2, within a sky region.

    Parameters
    ----------
    n : int
        Number of galaxies.
    center : (float, float) or `~astropy.coordinates.SkyCoord`, optional
        Centre (RA, Dec in deg) of a spherical cap; needs ``radius_deg``.
    radius_deg : float or `~astropy.units.Quantity`, optional
        Cap radius (deg).
    ra_range, dec_range : (float, float), optional
        An RA/Dec box in degrees instead of a cap (RA may wrap through 0).
        With neither a cap nor a box, the whole sky.
    distance_range : (float, float) or `~astropy.units.Quantity`
        Luminosity-distance limits, Mpc; p(d) is proportional to d^2 in between.
    seed : int or `numpy.random.Generator`, optional
        Random seed: the same seed gives the same catalog.
    mass_from : GalaxyCatalog, optional
        Draw stellar masses with replacement from this catalog's finite
        positive masses; default log-normal, log10 M = 10.0 +/- 0.5 dex.
    name : str
        Catalog name.

    Returns
    -------
    GalaxyCatalog
        Magnitudes and SFR are NaN; ids are ``SYN0000001``, ...
    """
    rng = np.random.default_rng(seed)
    n = int(n)
    if center is not None:
        if radius_deg is None or ra_range is not None or dec_range is not None:
            raise ValueError("give a cap (center and radius_deg) or a box (ra_range, dec_range), not both")
        if hasattr(center, "icrs"):
            center = (center.icrs.ra.deg, center.icrs.dec.deg)
        radius = _value(radius_deg, u.deg)
        if not 0 < radius <= 180:
            raise ValueError(f"radius_deg must be in (0, 180], got {radius}")
        ra, dec = _cap(rng, n, tuple(map(float, center)), radius)
    elif ra_range is not None or dec_range is not None:
        ra, dec = _box(rng, n, ra_range or (0.0, 360.0), dec_range or (-90.0, 90.0))
    else:
        ra, dec = _cap(rng, n, (0.0, 90.0), 180.0)
    d_lo, d_hi = _value(distance_range, u.Mpc)
    if not 0 <= d_lo < d_hi:
        raise ValueError(f"distance_range must satisfy 0 <= min < max, got {distance_range}")
    # Inverse CDF of p(d) ~ d^2 on [d_lo, d_hi].
    distance = np.cbrt(d_lo**3 + rng.uniform(0, 1, n) * (d_hi**3 - d_lo**3))
    if mass_from is not None:
        pool = mass_from.mass_msun[np.isfinite(mass_from.mass_msun) & (mass_from.mass_msun > 0)]
        if pool.size == 0:
            raise ValueError(f"mass_from catalog {mass_from.name!r} has no finite masses")
        mass = rng.choice(pool, n, replace=True)
    else:
        mass = 10 ** rng.normal(LOG_MASS_MEAN, LOG_MASS_SIGMA, n)
    nan = np.full(n, np.nan)
    return GalaxyCatalog(
        id=np.char.add("SYN", np.char.zfill(np.arange(1, n + 1).astype(str), 7)),
        ra_deg=ra,
        dec_deg=dec,
        distance_mpc=distance,
        mag_b=nan,
        mag_k=nan.copy(),
        mass_msun=mass,
        sfr_msun_yr=nan.copy(),
        source=f"synthetic_catalog(n={n}, seed={seed!r})",
        name=name,
    )


def uniform_in_volume(localization, n, *, level=0.9, seed=None, mass_from=None, name="synthetic"):
    """``n`` galaxies at constant number density inside a sky map's credible volume.

    Cells are drawn in proportion to the volume of their part of the region,
    distances with p(r) ~ r^2 inside the cell's interval, and positions
    uniformly within the cell. The density is ``n / V``, V the credible volume.

    Parameters
    ----------
    localization : piso.localization.Localization
        A 3D sky map.
    n : int
        Number of galaxies.
    level : float
        Credible level of the volume.
    seed, mass_from, name
        As for :func:`synthetic_catalog`.

    Returns
    -------
    GalaxyCatalog
    """
    import astropy_healpix as ah

    rng = np.random.default_rng(seed)
    cells, r_lo, r_hi = localization.credible_intervals(level)
    vol = localization.pixel_area_sr[cells] * (r_hi**3 - r_lo**3) / 3
    pick = rng.choice(cells.size, size=int(n), p=vol / vol.sum())
    order = localization.order[cells[pick]].astype(np.int64)
    ipix = (localization.uniq[cells[pick]].astype(np.int64) - 4 * (np.int64(1) << (2 * order)))
    sub = 10  # sub-pixels of ~arcsec size within the cell
    fine = 29 if order.max() + sub > 29 else int(order.max()) + sub
    shift = 2 * (fine - order)
    ipix_fine = (ipix << shift) + (rng.random(ipix.size) * (np.int64(1) << shift)).astype(np.int64)
    lon, lat = ah.healpix_to_lonlat(ipix_fine, 2**fine, dx=rng.random(ipix.size),
                                    dy=rng.random(ipix.size), order="nested")
    u3 = rng.random(ipix.size)
    lo3, hi3 = r_lo[pick] ** 3, r_hi[pick] ** 3
    dist = np.cbrt(lo3 + u3 * (hi3 - lo3))
    cat = synthetic_catalog(int(n), seed=rng, mass_from=mass_from, name=name)
    cat.ra_deg = lon.to_value(u.deg) % 360.0
    cat.dec_deg = lat.to_value(u.deg)
    cat.distance_mpc = dist
    cat.source = f"{name}: {int(n)} galaxies uniform in the {level:.0%} volume of {localization.path}"
    return cat


def uniform_in_area(localization, n, *, distance_range, level=0.9, seed=None, name="synthetic"):
    """``n`` galaxies uniform on the sky inside a (2D) map's credible area.

    Cells are drawn in proportion to their area, positions uniformly within the cell,
    distances with p(d) ~ d^2 in ``distance_range`` (a 2D map has no distance layers).

    Parameters
    ----------
    localization : piso.localization.Localization
        A sky map (2D or 3D; only its sky probability is used).
    n : int
        Number of galaxies.
    distance_range : (float, float) or Quantity
        Distances, Mpc unless given with a unit.
    level : float
        Credible level of the area.
    seed, name
        As for :func:`synthetic_catalog`.

    Returns
    -------
    GalaxyCatalog
    """
    import astropy_healpix as ah

    rng = np.random.default_rng(seed)
    cells = np.flatnonzero(localization.credible_area_cells(level))
    area = localization.pixel_area_sr[cells]
    pick = rng.choice(cells.size, size=int(n), p=area / area.sum())
    order = localization.order[cells[pick]].astype(np.int64)
    ipix = localization.uniq[cells[pick]].astype(np.int64) - 4 * (np.int64(1) << (2 * order))
    lon, lat = ah.healpix_to_lonlat(ipix, 2**order, dx=rng.random(int(n)), dy=rng.random(int(n)),
                                    order="nested")
    cat = synthetic_catalog(int(n), seed=rng, distance_range=distance_range, name=name)
    cat.ra_deg = lon.to_value(u.deg) % 360.0
    cat.dec_deg = lat.to_value(u.deg)
    cat.source = f"{name}: {int(n)} galaxies uniform in the {level:.0%} area of {localization.path}"
    return cat
