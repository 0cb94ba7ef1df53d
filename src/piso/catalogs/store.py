"""A galaxy catalog ingested once into a HEALPix-partitioned Parquet store, queried per event.

>>> from piso.catalogs.store import ingest, open_store
>>> ingest("GLADE+.txt", "~/.local/share/piso/glade+")           # doctest: +SKIP
>>> store = open_store("glade+")                                  # doctest: +SKIP
>>> galaxies = store.query(localization, level=0.99, distance_range=(0, 400))  # doctest: +SKIP

The layout is HATS (Hierarchical Adaptive Tiling Scheme, the format of LSDB):
``dataset/Norder=K/Dir=D/Npix=P.parquet`` partitions of at most ``max_rows``
galaxies, rows sorted by ``_healpix_29``, with ``hats.properties``,
``partition_info.csv``, ``dataset/_metadata`` and ``skymap.fits``, so
``lsdb.read_hats(STORE)`` opens it too. See :mod:`piso.catalogs._layout`.

A query reads only the partition files that meet the region, and in them only
the row groups whose ``_healpix_29`` range meets it and whose distance range
meets the query's (a distance range, or the credible volume's per-cell distance
intervals): in a layout-2 store rows are sorted by distance, so a row group is a
distance slab. Only the columns asked for are read.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import astropy.units as u
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..errors import PisoError
from . import _layout as L
from .ingest import StoreInfo, ingest
from .model import GalaxyCatalog

__all__ = ["CatalogStore", "StoreInfo", "columns_for_weight", "ingest", "is_store", "open_store"]

GLADE_URL = "https://glade.elte.hu"


#: Stored column each weight term reads (see :mod:`piso.weighting`).
WEIGHT_COLUMNS = {"mass": "mass", "sfr": "sfr", "lum_b": "mag_b", "lum_k": "mag_k", "uniform": None}


def columns_for_weight(scheme) -> tuple:
    """The stored columns a plan weighted by ``scheme`` reads besides id, position and distance.

    >>> columns_for_weight("2*sfr+1*mass")
    ('sfr', 'mass')
    """
    from ..weighting import parse_scheme

    names = (WEIGHT_COLUMNS[name] for _, name in parse_scheme(scheme))
    return tuple(dict.fromkeys(n for n in names if n))


def _open_partition(path):
    """Open one partition file (the only place a query opens data files)."""
    try:
        return pq.ParquetFile(path)
    except (OSError, pa.ArrowException) as exc:  # ArrowInvalid for a truncated file
        raise PisoError(f"{path}: truncated or corrupt store partition ({' '.join(str(exc).split())}); "
                        "ingest the catalog again (piso catalog ingest ... --force)") from None


def _resolve(path_or_name):
    """A store path from a path or a bare name (looked up in the catalog folder)."""
    text = str(path_or_name)
    path = Path(text).expanduser()
    if path.exists() or "/" in text or "\\" in text:
        return path, None
    return L.default_catalog_dir() / text, text


def is_store(path_or_name) -> bool:
    """Whether ``path_or_name`` is a catalog store (finished or not) or the name of one.

    An unfinished store counts, so that :func:`open_store` can say how to resume it.
    """
    path, _ = _resolve(path_or_name)
    return path.is_dir() and ((path / L.MANIFEST).is_file() or (path / L.WORK / L.JOURNAL).is_file())


def open_store(path_or_name) -> "CatalogStore":
    """Open a finished catalog store.

    Parameters
    ----------
    path_or_name : str or path-like
        A store directory, or a name such as ``"glade+"`` for
        ``$PISO_CATALOG_DIR/glade+`` (default ``~/.local/share/piso/glade+``).

    Raises
    ------
    PisoError
        If there is no store there (the message says how to make one), or its
        ingest has not finished (the message says how to resume it).
    """
    path, name = _resolve(path_or_name)
    if not path.exists():
        what = f"no galaxy catalog store {name!r} (looked in {path})" if name else f"{path}: no such catalog store"
        raise PisoError(
            f"{what}; ingest GLADE+ once with 'piso catalog ingest GLADE+.txt --out {path}' "
            f"(GLADE+.txt, about 6 GB, from {GLADE_URL})"
        )
    journal = path / L.WORK / L.JOURNAL
    if not (path / L.COMPLETE).is_file():
        if journal.is_file():
            try:
                source = json.loads(journal.read_text())["identity"]["path"]
            except (OSError, ValueError, KeyError):
                source = "SOURCE"
            raise PisoError(
                f"{path}: ingest not finished; rerun piso catalog ingest {source} --out {path} to resume"
            )
        raise PisoError(f"{path} is not a piso catalog store (no {L.COMPLETE} or {L.MANIFEST})")
    try:
        manifest = json.loads((path / L.MANIFEST).read_text())
    except (OSError, ValueError) as exc:
        raise PisoError(f"{path}: unreadable store manifest {L.MANIFEST} ({exc})") from None
    if manifest.get("format") != L.FORMAT_NAME or manifest.get("format_version", 0) > L.FORMAT_VERSION:
        source = manifest.get("source", "SOURCE")
        raise PisoError(f"{path}: not a catalog store this piso can read (format {manifest.get('format')!r}, "
                        f"layout version {manifest.get('format_version')!r}; this piso reads 1 to "
                        f"{L.FORMAT_VERSION}); ingest it again: piso catalog ingest {source} --out {path} --force")
    return CatalogStore(path, manifest)


def _to_numpy(column):
    """A table column as numpy; nulls -> NaN (numbers) or '' (text)."""
    if pa.types.is_string(column.type) or pa.types.is_large_string(column.type):
        return column.fill_null("").to_numpy(zero_copy_only=False)
    return column.to_numpy()


@dataclass(eq=False)
class CatalogStore:
    """An opened catalog store: its manifest and the partition index."""

    path: Path
    """The store directory."""

    manifest: dict = field(repr=False)
    """Contents of ``piso_store.json``: source, counts, units, partitions."""

    last_query: dict = field(default=None, init=False, repr=False)
    """What the last :meth:`query` read: ``files`` opened, ``row_groups`` and ``rows_read``."""

    def __post_init__(self):
        self.path = Path(self.path)
        parts = np.asarray(self.manifest["partitions"], np.int64).reshape(-1, 3)
        self._order, self._pixel, self._rows = parts.T
        self._lo, self._hi = L.pixel_ranges(self._order, self._pixel)

    def __len__(self):
        return int(self.manifest["rows"])

    def __repr__(self):
        return f"<CatalogStore {self.manifest['name']!r}: {len(self)} galaxies at {str(self.path)!r}>"

    @property
    def name(self):
        """Short catalog name, e.g. ``"GLADE+"``."""
        return self.manifest["name"]

    @property
    def columns(self):
        """Stored column -> unit ('' if none)."""
        return dict(self.manifest["columns"])

    def info(self) -> dict:
        """Summary: rows, columns (with units), sky coverage, distance range, source, dates, layout.

        ``sky_fraction`` is the fraction of the sky's order-8 pixels that hold at
        least one galaxy.
        """
        m = self.manifest
        orders = sorted(set(self._order.tolist()))
        return {
            "path": str(self.path),
            "name": m["name"],
            "rows": m["rows"],
            "columns": dict(m["columns"]),
            "partitions": len(self._order),
            "partition_orders": orders,
            "sky_fraction": m["sky_fraction"],
            "distance_range_mpc": m["distance_range_mpc"],
            "source": m["source"],
            "created": m["created"],
            "piso_version": m["piso_version"],
            "layout": m.get("format_version", 1),
            "row_group_rows": m.get("row_group_rows"),
            "dropped": {k: v for k, v in m["counts"].items() if k != "lines"},
            "size_bytes": sum(f.stat().st_size for f in (self.path / L.DATASET).rglob("*") if f.is_file()),
        }

    # ------------------------------------------------------------ queries

    def _ranges(self, localization, level, pixels, order, volume=False):
        """Merged ``_healpix_29`` ranges of the region, or None for the whole sky.

        With ``volume``, also the region's cells as sorted, disjoint ranges
        ``(lo, hi)`` with their distance intervals ``(r_lo, r_hi)`` (Mpc).
        """
        if localization is not None and pixels is not None:
            raise ValueError("give a localization or pixels, not both")
        if volume and localization is None:
            raise ValueError("volume=True needs a localization")
        if localization is not None:
            if volume:
                if not localization.is_3d:
                    raise PisoError(f"{localization.path}: a 2D sky map has no credible volume; "
                                    "query its credible area with a distance range instead")
                cells, r_lo, r_hi = localization.credible_intervals(level)
            else:
                cells = np.flatnonzero(localization.credible_area_cells(level))
            cell_order = localization.order[cells].astype(np.int64)
            ipix = localization.uniq[cells] - (4 << 2 * cell_order)
            lo, hi = L.pixel_ranges(cell_order, ipix)
            merged = L.merge_ranges(lo, hi)
            if not volume:
                return merged, None
            sort = np.argsort(lo, kind="stable")
            return merged, (lo[sort], hi[sort], r_lo[sort], r_hi[sort])
        if pixels is not None:
            if order is None:
                raise ValueError("pixels need their HEALPix order (order=...)")
            order = int(order)
            pixels = np.atleast_1d(np.asarray(pixels, np.int64))
            if not 0 <= order <= L.INDEX_ORDER:
                raise ValueError(f"order must be in [0, {L.INDEX_ORDER}], not {order}")
            if pixels.size and (pixels.min() < 0 or pixels.max() >= 12 << 2 * order):
                raise ValueError(f"NESTED pixels at order {order} are 0 to {(12 << 2 * order) - 1}")
            return L.merge_ranges(*L.pixel_ranges(order, pixels)), None
        return None, None

    def partitions_for(self, localization=None, *, level=0.99, pixels=None, order=None, volume=False):
        """Relative paths of the partition files a query of this region may read."""
        ranges, _ = self._ranges(localization, level, pixels, order, volume)
        return [L.partition_path(o, p) for o, p in zip(*self._touched(ranges))]

    def _touched(self, ranges):
        if ranges is None:
            return self._order, self._pixel
        hit = L.overlaps(*ranges, self._lo, self._hi - 1)
        return self._order[hit], self._pixel[hit]

    def query(self, localization=None, *, level=0.99, volume=False, pixels=None, order=None,
              distance_range=None, columns=None, extra=()) -> GalaxyCatalog:
        """The galaxies in a sky region (or credible volume) and distance range.

        Only the row groups that can hold a galaxy of the region are read: those
        whose ``_healpix_29`` range meets the region and whose distance range
        meets the distance range, or with ``volume``, the distance intervals of
        the region's cells in that sky range (rows of a layout-2 store are sorted
        by distance, so a row group is a distance slab). The exact cut is then
        made on the rows read.

        Parameters
        ----------
        localization : piso.localization.Localization, optional
            Take the cells of its ``level`` credible area
            (:meth:`~piso.localization.Localization.credible_area_cells`).
        level : float
            Credible level of the area (or volume), with ``localization``.
        volume : bool
            Instead of the credible area, the galaxies inside the ``level``
            credible volume of a 3D map (dP/dV >= its threshold, as
            :meth:`~piso.localization.Localization.in_credible_volume`).
        pixels : array_like of int, optional
            NESTED HEALPix pixels at ``order``, instead of a localization.
        order : int, optional
            The order of ``pixels``.
        distance_range : (float, float) or `~astropy.units.Quantity`, optional
            Keep galaxies with min <= d_L <= max (Mpc).
        columns : sequence of str, optional
            Read only these stored columns besides ``id``, ``ra``, ``dec`` and
            ``distance`` (e.g. ``("mass",)`` for a plan weighted by stellar mass);
            core fields not read are NaN and ``extra`` holds only the extras named
            here or in ``extra``. Default: every column the source's reader gives.
        extra : sequence of str
            More stored columns to return in ``GalaxyCatalog.extra`` (e.g.
            ``"distance_err"``, ``"mag_w1"`` for GLADE+).

        Returns
        -------
        GalaxyCatalog
            Same fields as the source's reader gives (for GLADE+, as
            :func:`~piso.catalogs.read_glade_plus`), rows in input order. With
            neither a localization nor pixels, the whole sky.
        """
        ranges, cells = self._ranges(localization, level, pixels, order, volume)
        d_lo, d_hi = -np.inf, np.inf
        if distance_range is not None:
            d_lo, d_hi = (float(x) for x in u.Quantity(distance_range, u.Mpc).to_value(u.Mpc))
        core = [name for name, _ in L.CORE]
        if columns is None:
            names = list(self.manifest["extra"]) + [e for e in extra if e not in self.manifest["extra"]]
            wanted = core
        else:
            columns = [columns] if isinstance(columns, str) else list(columns)
            names = [c for c in dict.fromkeys(list(columns) + list(extra)) if c not in core]
            wanted = [c for c in core if c in ("id", "ra", "dec", "distance") or c in columns]
        missing = [e for e in names + wanted if e not in self.manifest["columns"]]
        if missing:
            raise PisoError(f"{self.path}: no stored column(s) {missing}; columns are {list(self.manifest['columns'])}")
        read = [L.INDEX_COLUMN, L.ROW_COLUMN] + wanted + names
        d_cut = distance_range is not None or cells is not None
        tables = []
        stats = self.last_query = {"files": 0, "row_groups": 0, "rows_read": 0}
        for o, p in zip(*self._touched(ranges)):
            pf = _open_partition(self.path / L.DATASET / L.partition_path(o, p))
            groups = _row_groups(pf, ranges, cells, (d_lo, d_hi) if d_cut else None)
            stats["files"] += 1
            if not groups:
                continue
            table = pf.read_row_groups(groups, columns=read)
            stats["row_groups"] += len(groups)
            stats["rows_read"] += table.num_rows
            keep = np.ones(table.num_rows, bool)
            if ranges is not None:
                keep &= L.inside(table[L.INDEX_COLUMN].to_numpy(), *ranges)
            if d_cut:
                distance = table["distance"].to_numpy()
                with np.errstate(invalid="ignore"):
                    keep &= (distance >= d_lo) & (distance <= d_hi)
                if cells is not None:
                    sub = np.flatnonzero(keep)
                    keep[sub] = localization.in_credible_volume(table["ra"].to_numpy()[sub],
                                                                table["dec"].to_numpy()[sub],
                                                                distance[sub], level)
            tables.append(table.filter(pa.array(keep)) if not keep.all() else table)
        if tables:
            table = pa.concat_tables(tables)
        else:
            schema = pq.read_schema(self.path / L.DATASET / "_common_metadata")
            table = schema.empty_table().select(read)
        # input order; permuting numpy arrays is much faster than an Arrow take
        perm = np.argsort(table[L.ROW_COLUMN].to_numpy(), kind="stable")
        nan = np.full(len(perm), np.nan)
        return GalaxyCatalog(
            **{L.CORE_FIELDS[name]: _to_numpy(table[name])[perm] if name in wanted else nan for name in core},
            source=str(self.path),
            name=self.name,
            extra={name: _to_numpy(table[name])[perm] for name in names},
        )


def _statistics(pf, name, dtype):
    """Per row group: (min, max) of a column, whether they are known, and whether it is all null."""
    md = pf.metadata
    i = pf.schema_arrow.get_field_index(name)
    n = md.num_row_groups
    lo, hi = np.zeros(n, dtype), np.zeros(n, dtype)
    known, empty = np.zeros(n, bool), np.zeros(n, bool)
    for g in range(n):
        group = md.row_group(g)
        s = group.column(i).statistics
        if s is None:
            continue
        if s.has_min_max:
            lo[g], hi[g], known[g] = s.min, s.max, True
        elif s.has_null_count and s.null_count == group.num_rows:
            empty[g] = True
    return lo, hi, known, empty


def _row_groups(pf, ranges, cells, drange):
    """Row groups of a partition file that may hold a galaxy of the query (list of int)."""
    n = pf.metadata.num_row_groups
    ok = np.ones(n, bool)
    if ranges is not None:
        lo, hi, sky_known, _ = _statistics(pf, L.INDEX_COLUMN, np.int64)
        ok[sky_known] = L.overlaps(*ranges, lo[sky_known], hi[sky_known])
    if drange is not None:
        d_min, d_max, known, empty = _statistics(pf, "distance", np.float64)
        ok &= ~empty  # rows without a distance never pass a distance cut
        want_lo, want_hi = np.full(n, drange[0]), np.full(n, drange[1])
        if cells is not None:  # the distance envelope of the region's cells in each group's sky range
            c_lo, c_hi, r_lo, r_hi = cells
            a = np.where(sky_known, np.searchsorted(c_hi, lo, side="right"), 0)
            b = np.where(sky_known, np.searchsorted(c_lo, hi, side="right"), c_lo.size)
            ok &= b > a
            if ok.any():
                idx = np.stack([a[ok], b[ok]], axis=1).ravel()
                envelope_lo = np.minimum.reduceat(np.append(r_lo, np.inf), idx)[::2]
                envelope_hi = np.maximum.reduceat(np.append(r_hi, -np.inf), idx)[::2]
                # the exact cut is dP/dV >= threshold: widen by a rounding margin
                margin = 1e-9 * np.maximum(envelope_hi, 1.0)
                want_lo[ok] = np.maximum(want_lo[ok], envelope_lo - margin)
                want_hi[ok] = np.minimum(want_hi[ok], envelope_hi + margin)
        ok[known] &= (d_max[known] >= want_lo[known]) & (d_min[known] <= want_hi[known])
    return np.flatnonzero(ok).tolist()
