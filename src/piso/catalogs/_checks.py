"""Column conversion and row validation shared by the catalog readers."""

import logging

import numpy as np

from ..errors import PisoError
from .known import MISSING_STRINGS

log = logging.getLogger("piso.catalogs")

MISSING_DISTANCE_POLICIES = ("drop", "keep")


def as_float(column, *, name, source):
    """A table column as float64 with NaN for masked or missing entries.

    Text columns are parsed, with ``null``, ``--``, ``<NA>`` etc. read as missing.

    Raises
    ------
    PisoError
        If an entry is not a number.
    """
    mask = np.ma.getmaskarray(column) if hasattr(column, "mask") else None
    data = np.asarray(getattr(column, "data", column))
    if data.dtype.kind in "SU":
        data = np.char.strip(data.astype(str))
        missing = np.isin(np.char.lower(data), list(MISSING_STRINGS))
        out = np.full(data.shape, np.nan)
        try:
            out[~missing] = data[~missing].astype(np.float64)
        except ValueError:
            for i in np.flatnonzero(~missing):
                try:
                    float(data[i])
                except ValueError:
                    raise PisoError(
                        f"{source}: column {name!r} row {i + 1}: cannot read {str(data[i])!r} as a number"
                    ) from None
            raise
    elif data.dtype.kind in "biuf":
        out = data.astype(np.float64)
    else:
        raise PisoError(f"{source}: column {name!r} has type {data.dtype}, expected numbers")
    if mask is not None and mask.any():
        out = np.where(mask, np.nan, out)
    return out


def as_str(column):
    """A table column as a str array (bytes decoded, whitespace stripped); missing -> ''."""
    data = np.asarray(getattr(column, "data", column))
    if data.dtype.kind == "S":
        data = np.char.decode(data, "utf-8", "replace")
    out = np.char.strip(data.astype(str))
    if hasattr(column, "mask"):
        out = np.where(np.ma.getmaskarray(column), "", out)
    return out


def has_missing_str(values):
    """Whether a str array has any empty/``null``/``<NA>``-like entry."""
    return bool(np.isin(np.char.lower(values), list(MISSING_STRINGS)).any())


def _describe(catalog, rows, index):
    """``row R (id 'X')`` for error messages; R counts data rows from 1."""
    return f"row {rows[index] + 1} (id {str(catalog.id[index])!r})"


def validate(catalog, rows, *, columns, has_distance, drop_invalid, missing_distance):
    """Check positions and distances; drop or reject bad rows.

    Parameters
    ----------
    catalog : GalaxyCatalog
        Freshly read galaxies.
    rows : ndarray of int
        Each galaxy's 0-based data row in the file, for messages.
    columns : dict
        Field -> column name used, for messages.
    has_distance : bool
        Whether the file had a distance (or redshift) column at all.
    drop_invalid : bool
        Drop rows with a bad position or distance (logged warning) instead of
        raising `PisoError`.
    missing_distance : {"drop", "keep"}
        What to do with rows whose distance is missing when the file has a
        distance column: drop them (logged warning with the count) or keep
        them with NaN distance.

    Returns
    -------
    GalaxyCatalog
    """
    if missing_distance not in MISSING_DISTANCE_POLICIES:
        raise ValueError(f"missing_distance must be one of {MISSING_DISTANCE_POLICIES}")
    source = catalog.source
    # RA of exactly 360 deg is the same place as 0 deg.
    catalog.ra_deg[catalog.ra_deg == 360.0] = 0.0
    ra, dec = catalog.ra_deg, catalog.dec_deg
    with np.errstate(invalid="ignore"):
        bad_pos = ~(np.isfinite(ra) & np.isfinite(dec) & (ra >= 0) & (ra < 360) & (np.abs(dec) <= 90))
    with np.errstate(invalid="ignore"):
        bad_dist = ~np.isnan(catalog.distance_mpc) & ~(
            np.isfinite(catalog.distance_mpc) & (catalog.distance_mpc > 0)
        )
    keep = np.ones(len(catalog), bool)
    for bad, what, col, value in [
        (
            bad_pos,
            "RA outside [0, 360) deg, Dec outside [-90, 90] deg, or a missing position",
            f"{columns.get('ra')!r}/{columns.get('dec')!r}",
            lambda i: f"RA={float(ra[i])!r}, Dec={float(dec[i])!r}",
        ),
        (
            bad_dist,
            "a negative, zero or infinite distance",
            repr(columns.get("distance") or columns.get("redshift")),
            lambda i: f"distance={float(catalog.distance_mpc[i])!r} Mpc",
        ),
    ]:
        count = int(bad.sum())
        if not count:
            continue
        first = int(np.flatnonzero(bad)[0])
        message = (
            f"{source}: {count} row(s) with {what} (column {col}); "
            f"first at {_describe(catalog, rows, first)}: {value(first)}"
        )
        if not drop_invalid:
            raise PisoError(message + "; fix or remove those rows")
        log.warning("%s; dropped", message)
        keep &= ~bad
    if has_distance:
        missing = keep & np.isnan(catalog.distance_mpc)
        count = int(missing.sum())
        if count and missing_distance == "drop":
            log.warning(
                "%s: dropped %d of %d galaxies with no distance (column %r): "
                "a plan weights galaxies by their distance",
                source, count, len(catalog), columns.get("distance") or columns.get("redshift"),
            )
            keep &= ~missing
    else:
        log.info("%s: no distance or redshift column; distances are unknown (NaN)", source)
    keep &= ~_duplicates(catalog, rows, keep, drop=drop_invalid)
    return catalog if keep.all() else catalog.select(keep)


def _duplicates(catalog, rows, keep, *, drop):
    """Rows that repeat an earlier galaxy: the same id, or the same position and distance.

    A row identical to an earlier one (id, position, distance) is dropped with a
    warning giving the count; an id given to two different galaxies is an error
    (a galaxy could be claimed twice under one id) unless ``drop`` (later ones dropped).
    """
    n = len(catalog)
    dup = np.zeros(n, bool)
    if n < 2:
        return dup
    idx = np.flatnonzero(keep)
    ids = np.asarray(catalog.id).astype(str)[idx]
    _, first, inverse = np.unique(ids, return_index=True, return_inverse=True)
    placeholder = np.isin(np.char.lower(np.char.strip(ids)), list(MISSING_STRINGS) + ["---", "-", "--"])
    repeat_id = (first[inverse] != np.arange(idx.size)) & ~placeholder  # '---', '' etc. are no ids
    ra, dec, dist = (np.asarray(a, float)[idx] for a in (catalog.ra_deg, catalog.dec_deg, catalog.distance_mpc))
    order = np.lexsort((dist, dec, ra))
    same = np.zeros(idx.size, bool)
    if idx.size > 1:
        eq = ((ra[order][1:] == ra[order][:-1]) & (dec[order][1:] == dec[order][:-1])
              & ((dist[order][1:] == dist[order][:-1]) | (np.isnan(dist[order][1:]) & np.isnan(dist[order][:-1]))))
        # mark every member of a run of equal rows but the first in file order
        group = np.concatenate([[0], np.cumsum(~eq)])
        first_in_group = np.full(group[-1] + 1, idx.size)
        np.minimum.at(first_in_group, group, order)
        same[order] = order != first_in_group[group]
    # the same id on a different galaxy: its first row is not at the same place
    first_row = first[inverse]
    conflict = repeat_id & ~((ra == ra[first_row]) & (dec == dec[first_row])
                             & ((dist == dist[first_row]) | (np.isnan(dist) & np.isnan(dist[first_row]))))
    source = catalog.source
    if conflict.any() and not drop:
        k = int(np.flatnonzero(conflict)[0])
        j = int(first_row[k])
        raise PisoError(f"{source}: {int(conflict.sum())} row(s) reuse the id of a different galaxy; first: "
                        f"id {str(ids[k])!r} at row {rows[idx[j]] + 1} and row {rows[idx[k]] + 1}; "
                        "give every galaxy its own id")
    drop_rows = repeat_id | same
    if drop_rows.any():
        log.warning("%s: %d duplicated galaxy row(s) dropped (same id, or same position and distance as "
                    "an earlier row; first at row %d)", source, int(drop_rows.sum()),
                    rows[idx[int(np.flatnonzero(drop_rows)[0])]] + 1)
    dup[idx[drop_rows]] = True
    return dup
