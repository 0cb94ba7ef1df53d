"""On-disk layout of a piso catalog store (HATS-compatible) and its HEALPix index arithmetic.

A store is a directory::

    STORE/
    ├── hats.properties          HATS catalog properties (key=value)
    ├── partition_info.csv       Norder,Npix of every partition
    ├── skymap.fits              galaxy counts per HEALPix pixel (NESTED, order SKYMAP_ORDER)
    ├── piso_store.json          piso manifest: source, counts, units, partitions
    ├── _COMPLETE                written last: the store is finished
    ├── dataset/
    │   ├── _common_metadata     Parquet schema (with units)
    │   ├── _metadata            schema + row-group statistics of every partition file
    │   └── Norder=K/Dir=D/Npix=P.parquet    D = P // 10000 * 10000
    └── .ingest/                 journal and shards while an ingest runs (removed at the end)

Layout 2 (``format_version`` 2 in the manifest): rows in a partition file are sorted by
``(distance, _healpix_29, _row)`` and written in row groups of ``row_group_rows``
galaxies, so each row group is a distance slab whose min/max statistics (and its
``_healpix_29`` range) let a query skip it without reading it. Layout 1 (piso before
issue 12) sorted rows by ``_healpix_29`` only; such stores are still read, with
pruning by sky position only.
"""

import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = []

#: Order of the fine spatial index column (HATS convention).
INDEX_ORDER = 29
INDEX_COLUMN = "_healpix_29"
#: Source row of each galaxy: 1-based line number for GLADE+ text, row number for a table.
ROW_COLUMN = "_row"

MANIFEST = "piso_store.json"
COMPLETE = "_COMPLETE"
WORK = ".ingest"
JOURNAL = "journal.json"
DATASET = "dataset"
PROPERTIES = "hats.properties"
PARTITION_INFO = "partition_info.csv"
SKYMAP = "skymap.fits"

#: Order of the counts map used to choose partitions (and written as skymap.fits).
SKYMAP_ORDER = 8

FORMAT_NAME = "piso-catalog-store"
FORMAT_VERSION = 2
"""Layout written by this piso (1: rows sorted by ``_healpix_29``; 2: by distance)."""

#: Core columns (name, unit) every store has, in GalaxyCatalog field order.
CORE = (
    ("id", None), ("ra", "deg"), ("dec", "deg"), ("distance", "Mpc"),
    ("mag_b", "mag"), ("mag_k", "mag"), ("mass", "solMass"), ("sfr", "solMass / yr"),
)  # fmt: skip
#: Core column -> GalaxyCatalog attribute.
CORE_FIELDS = {
    "id": "id", "ra": "ra_deg", "dec": "dec_deg", "distance": "distance_mpc", "mag_b": "mag_b",
    "mag_k": "mag_k", "mass": "mass_msun", "sfr": "sfr_msun_yr",
}  # fmt: skip
#: Units of the extra columns piso knows.
EXTRA_UNITS = {
    "distance_err": "Mpc", "mag_w1": "mag", "z_cmb": "", "dist_flag": "", "mass_flag": "",
    "merger_rate_log10_gyr": "dex(1 / Gyr)", "z": "",
}  # fmt: skip


def partition_path(order, pixel):
    """Relative path of a partition file: ``Norder=K/Dir=D/Npix=P.parquet``."""
    order, pixel = int(order), int(pixel)
    return f"Norder={order}/Dir={pixel // 10000 * 10000}/Npix={pixel}.parquet"


def healpix_29(ra_deg, dec_deg):
    """NESTED pixel index at order 29 of each position (int64)."""
    import healpy as hp

    return hp.ang2pix(1 << INDEX_ORDER, np.asarray(ra_deg, float), np.asarray(dec_deg, float),
                      nest=True, lonlat=True).astype(np.int64)


def pixel_ranges(order, pixels):
    """``_healpix_29`` ranges [lo, hi) covered by NESTED pixels at ``order`` (arrays, not merged)."""
    order = np.broadcast_to(np.asarray(order, np.int64), np.shape(pixels))
    pixels = np.asarray(pixels, np.int64)
    shift = 2 * (INDEX_ORDER - order)
    return pixels << shift, (pixels + 1) << shift


def merge_ranges(lo, hi):
    """Sort and merge overlapping or touching [lo, hi) ranges."""
    lo, hi = np.asarray(lo, np.int64), np.asarray(hi, np.int64)
    if lo.size == 0:
        return lo, hi
    order = np.argsort(lo, kind="stable")
    lo, hi = lo[order], hi[order]
    reach = np.maximum.accumulate(hi)
    # a new run starts where a range begins beyond everything before it
    start = np.ones(lo.size, bool)
    start[1:] = lo[1:] > reach[:-1]
    first = np.flatnonzero(start)
    last = np.append(first[1:], lo.size) - 1
    return lo[first], reach[last]


def overlaps(qlo, qhi, lo, hi_inclusive):
    """Which closed intervals [lo, hi_inclusive] meet any merged query range [qlo, qhi)."""
    j = np.searchsorted(qhi, np.asarray(lo, np.int64), side="right")
    ok = j < qlo.size
    out = np.zeros(np.shape(lo), bool)
    out[ok] = qlo[j[ok]] <= np.asarray(hi_inclusive, np.int64)[ok]
    return out


def inside(index, qlo, qhi):
    """Whether each ``_healpix_29`` value lies in one of the merged ranges."""
    j = np.searchsorted(qlo, index, side="right") - 1
    ok = j >= 0
    out = np.zeros(index.shape, bool)
    out[ok] = index[ok] < qhi[j[ok]]
    return out


def default_catalog_dir():
    """Where named stores live: ``$PISO_CATALOG_DIR``, else ``~/.local/share/piso``."""
    env = os.environ.get("PISO_CATALOG_DIR")
    return Path(env).expanduser() if env else Path.home() / ".local" / "share" / "piso"


def atomic_write(path, data):
    """Write bytes or text to ``path`` through a temp file in the same folder and ``os.replace``."""
    path = Path(path)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
