"""Galaxy-weighted localization probability (Rana & Mooley 2019, §2 and flowchart step 3).

Each galaxy *i* of a catalog gets a weight :math:`w_i` (stellar mass, B- or
K-band luminosity, star-formation rate, uniform, or a linear combination such
as ``"2*sfr+1*mass"``) and a galaxy-weighted probability

.. math::

    p_i = \\frac{w_i \\, dP/dV(\\mathbf{x}_i)}{\\sum_j w_j \\, dP/dV(\\mathbf{x}_j)},

normalised over every catalog galaxy with a valid weight. For a 2D-only sky
map (no distance layers), :math:`dP/dV` is replaced by :math:`dP/d\\Omega`
and galaxies are restricted to a distance range that the user must give; a
:class:`PisoWarning` says so.

Missing values (NaN, or negative) in a weight column are handled by the
``missing`` option:

``"median"``
    the median of the finite values of the same term (the default);
``"min"``
    their minimum (a conservative choice for faint, unmeasured galaxies);
``"zero"``
    zero: galaxies without the quantity cannot be the host;
``"drop"``
    NaN: the galaxy gets weight NaN and probability zero (callers drop it).

A linear combination fills each term separately before summing; with
``"drop"`` a galaxy missing any term is dropped. The terms are added as
given (``X*sfr + Y*mass`` mixes M☉/yr and M☉ exactly as the paper writes it).
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass

import astropy.units as u
import numpy as np

from .errors import PisoError, PisoWarning

__all__ = (
    "WEIGHT_SCHEMES",
    "MISSING_POLICIES",
    "GalaxyProbabilities",
    "PisoWarning",
    "galaxy_probabilities",
    "galaxy_weights",
    "parse_scheme",
)

#: The basic weight schemes; linear combinations such as ``"2*sfr+1*mass"`` are also accepted.
WEIGHT_SCHEMES = ("mass", "lum_b", "lum_k", "sfr", "uniform")

#: Ways to fill a missing weight value.
MISSING_POLICIES = ("median", "min", "zero", "drop")

_WHAT = {
    "mass": "stellar mass (mass_msun)",
    "sfr": "star-formation rate (sfr_msun_yr)",
    "lum_b": "B-band luminosity (mag_b)",
    "lum_k": "K-band luminosity (mag_k)",
    "uniform": "uniform weight",
}

_NUMBER = r"(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_TERM = re.compile(rf"^(?:({_NUMBER})\s*\*\s*)?([a-z_]+)(?:\s*\*\s*({_NUMBER}))?$")


def parse_scheme(scheme):
    """Parse a weight scheme into ``[(coefficient, name), ...]``.

    Parameters
    ----------
    scheme : str
        A name from :data:`WEIGHT_SCHEMES`, or a sum of terms ``coefficient*name``
        (the coefficient is optional and non-negative), e.g. ``"2*sfr+1e-10*mass"``.

    Returns
    -------
    list of (float, str)

    Raises
    ------
    PisoError
        For anything else.
    """
    text = str(scheme).strip().lower()
    terms = []
    if not text:
        raise PisoError("weight scheme is empty; use one of " + ", ".join(WEIGHT_SCHEMES))
    for part in text.split("+"):
        match = _TERM.match(part.strip())
        if not match or match.group(1) and match.group(3):
            raise PisoError(
                f"cannot read weight scheme {scheme!r}: expected a sum of terms "
                f"'coefficient*name' with names from {', '.join(WEIGHT_SCHEMES)}"
            )
        coef_text, name, coef_after = match.groups()
        if name not in WEIGHT_SCHEMES:
            raise PisoError(
                f"unknown weight {name!r} in scheme {scheme!r}; use {', '.join(WEIGHT_SCHEMES)}"
            )
        coef = float(coef_text or coef_after or 1.0)
        terms.append((coef, name))
    if sum(c for c, _ in terms) <= 0:
        raise PisoError(f"weight scheme {scheme!r} has no positive coefficient")
    return terms


def _catalog_name(catalog):
    for attr in ("source", "path", "name"):
        value = getattr(catalog, attr, None)
        if value:
            return str(value)
    return "the galaxy catalog"


def _term_values(catalog, name):
    """Raw values of one weight term (NaN where missing), float array of len(catalog)."""
    n = len(catalog)
    if name == "uniform":
        return np.ones(n)
    getter = {
        "mass": lambda: getattr(catalog, "mass_msun", None),
        "sfr": lambda: getattr(catalog, "sfr_msun_yr", None),
        "lum_b": lambda: catalog.lum_b() if hasattr(catalog, "lum_b") else None,
        "lum_k": lambda: catalog.lum_k() if hasattr(catalog, "lum_k") else None,
    }[name]
    values = getter()
    if values is None:
        return np.full(n, np.nan)
    if isinstance(values, u.Quantity):
        values = values.value
    values = np.asarray(values, dtype=np.float64).ravel()
    if values.size != n:
        raise PisoError(f"{_catalog_name(catalog)}: {name} column has {values.size} rows, not {n}")
    return np.where(np.isfinite(values) & (values >= 0), values, np.nan)


def _available(catalog):
    out = []
    for name in WEIGHT_SCHEMES:
        try:
            if np.any(np.isfinite(_term_values(catalog, name))):
                out.append(name)
        except Exception:
            pass
    return out


def galaxy_weights(catalog, scheme="mass", missing="median") -> np.ndarray:
    """Weight of each galaxy under ``scheme``.

    Parameters
    ----------
    catalog : piso.catalogs.GalaxyCatalog or similar
        Anything with ``__len__``, float arrays ``mass_msun``, ``sfr_msun_yr``
        (NaN = missing) and methods ``lum_b()``, ``lum_k()`` (L☉, NaN missing);
        only the attributes the scheme needs are used.
    scheme : str
        See :func:`parse_scheme`.
    missing : {"median", "min", "zero", "drop"}
        How to fill missing values, per term (see the module docstring).

    Returns
    -------
    numpy.ndarray
        Non-negative weights; NaN only with ``missing="drop"``.

    Raises
    ------
    PisoError
        For an unknown scheme or policy, or if a term's column is entirely
        missing (the message names the catalog and the scheme and lists the
        schemes the catalog does support).
    """
    if missing not in MISSING_POLICIES:
        raise PisoError(f"missing={missing!r}: use one of {', '.join(MISSING_POLICIES)}")
    terms = parse_scheme(scheme)
    n = len(catalog)
    total = np.zeros(n)
    for coef, name in terms:
        values = _term_values(catalog, name)
        finite = np.isfinite(values)
        if n and not np.any(finite):
            others = [s for s in _available(catalog) if s != name]
            raise PisoError(
                f"{_catalog_name(catalog)} has no {_WHAT[name]} for any galaxy, so weight scheme "
                f"{scheme!r} cannot be used; try --weight "
                + (" or ".join(repr(s) for s in others) if others else "'uniform'")
            )
        if not np.all(finite):
            if missing == "median":
                fill = np.median(values[finite])
            elif missing == "min":
                fill = np.min(values[finite])
            elif missing == "zero":
                fill = 0.0
            else:
                fill = np.nan
            values = np.where(finite, values, fill)
        total += coef * values
    return total


@dataclass
class GalaxyProbabilities:
    """Galaxy-weighted localization probabilities for one catalog and sky map."""

    probability: np.ndarray
    """Per galaxy: :math:`w_i\\,dP/dV_i` normalised over all catalog galaxies with a
    valid weight (sums to 1 over the catalog; 0 for dropped galaxies)."""

    dp_dv: np.ndarray
    """Per galaxy: 3D posterior density (Mpc⁻³), or dP/dΩ (sr⁻¹) for a 2D map."""

    weight: np.ndarray
    """Per galaxy weight (NaN if dropped)."""

    in_region: np.ndarray
    """Per galaxy: inside the ``level`` credible volume (3D), or inside the
    credible area and the distance range (2D)."""

    level: float
    """Credible level of the region."""

    scheme: str
    """Weight scheme used."""

    is_3d: bool
    """Whether dp_dv is a volume density (False: a 2D sky map)."""

    region_probability_2d: float
    """2D probability inside the ``level`` credible area (diagnostic; ≥ level)."""

    @property
    def region_probability(self) -> float:
        """Galaxy-weighted probability of the galaxies in the region."""
        return float(np.sum(self.probability[self.in_region]))

    def __len__(self):
        return self.probability.size


def _distance_range_mpc(distance_range):
    if distance_range is None:
        return None
    try:
        lo, hi = distance_range
    except (TypeError, ValueError):
        raise PisoError(f"distance range must be (min, max) in Mpc, got {distance_range!r}") from None
    lo, hi = (float(x.to_value(u.Mpc)) if isinstance(x, u.Quantity) else float(x) for x in (lo, hi))
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0 or hi <= lo:
        raise PisoError(f"distance range must satisfy 0 <= min < max, got ({lo}, {hi}) Mpc")
    return lo, hi


def galaxy_probabilities(
    localization, catalog, scheme="mass", level=0.9, distance_range=None, missing="median"
) -> GalaxyProbabilities:
    """Galaxy-weighted probability of every catalog galaxy.

    Parameters
    ----------
    localization : piso.localization.Localization
    catalog : piso.catalogs.GalaxyCatalog or similar
        Needs ``ra_deg``, ``dec_deg``, ``distance_mpc`` and the columns the
        weight scheme uses.
    scheme : str
        Weight scheme (:func:`parse_scheme`).
    level : float
        Credible level of the region that defines ``in_region``.
    distance_range : (float, float) or Quantity pair, optional
        Luminosity-distance range (Mpc). Required for a 2D sky map; for a 3D
        map, galaxies outside it (if given) are also excluded.
    missing : str
        Missing-value policy (:func:`galaxy_weights`).

    Returns
    -------
    GalaxyProbabilities

    Raises
    ------
    PisoError
        If the 2D map has no ``distance_range``, or no galaxy with a valid
        weight lies in the region (e.g. the catalog does not reach the event's
        distance).

    Warns
    -----
    PisoWarning
        For a 2D sky map.
    """
    ra = np.asarray(catalog.ra_deg, dtype=np.float64)
    dec = np.asarray(catalog.dec_deg, dtype=np.float64)
    dist = np.asarray(catalog.distance_mpc, dtype=np.float64)
    weight = galaxy_weights(catalog, scheme, missing)
    drange = _distance_range_mpc(distance_range)
    if drange is None:
        in_range = np.ones(ra.size, dtype=bool)
    else:
        in_range = (dist >= drange[0]) & (dist <= drange[1])
    mapname = localization.path

    if localization.is_3d:
        density = localization.volume_density(ra, dec, dist)
        rho = localization.volume_density_threshold(level)
        in_region = np.nan_to_num(density, nan=-1.0) >= rho
    else:
        if drange is None:
            raise PisoError(
                f"{mapname} is a 2D sky map (no distance layers): give a distance range "
                "(e.g. --distance-range 0 200) to select galaxies"
            )
        warnings.warn(
            f"{mapname} has no distance information: galaxies are weighted by the 2D "
            f"density dP/dΩ within {drange[0]:g}-{drange[1]:g} Mpc only",
            PisoWarning,
            stacklevel=2,
        )
        density = localization.sky_density(ra, dec)
        in_region = localization.in_credible_area(ra, dec, level)
    density = np.where(np.isfinite(density) & in_range, density, 0.0)
    in_region &= in_range

    valid = np.isfinite(weight)
    score = np.where(valid, weight, 0.0) * density
    total = float(np.sum(score))
    if not np.any(in_region & valid & (score > 0)) or total <= 0:
        raise PisoError(_empty_region_message(localization, catalog, dist, level, drange))
    probability = score / total
    region_p2 = float(np.sum(localization.probability()[localization.credible_area_cells(level)]))
    return GalaxyProbabilities(
        probability=probability,
        dp_dv=density,
        weight=weight,
        in_region=in_region,
        level=float(level),
        scheme=str(scheme),
        is_3d=localization.is_3d,
        region_probability_2d=region_p2,
    )


def _empty_region_message(localization, catalog, dist, level, drange):
    finite = dist[np.isfinite(dist)]
    cat_range = f"{finite.min():.1f}-{finite.max():.1f} Mpc" if finite.size else "no distances"
    where = f"the {level:.0%} credible {'volume' if localization.is_3d else 'area'}"
    if drange is not None:
        where += f" within {drange[0]:g}-{drange[1]:g} Mpc"
    try:
        mean, std = localization.distance_summary()
        event = f"event at {mean.to_value(u.Mpc):.0f} ± {std.to_value(u.Mpc):.0f} Mpc"
    except PisoError:
        event = "event distance unknown (2D map)"
    return (
        f"no galaxy of {_catalog_name(catalog)} ({len(catalog)} galaxies, {cat_range}) with a "
        f"valid weight lies in {where} of {localization.path} ({event})"
    )
