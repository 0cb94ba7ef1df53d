"""GLADE+ (Dálya et al. 2022, MNRAS 514, 1403) in its native text format.

``GLADE+.txt`` has no header and 40 whitespace-separated columns, with the
literal string ``null`` for missing values (column list dated 29/04/2022 from
glade.elte.hu, as used by FIGARO and gwcosmo). The same 40 columns with a
header line, as CSV, are read by :func:`piso.catalogs.read_catalog` through
:func:`from_glade_columns`, so both forms give identical catalogs.

Kept: galaxies (object type ``G``); quasars (``Q``, from SDSS-DR16Q) are
dropped and counted in the log.
"""

import gzip
import logging
from pathlib import Path

import numpy as np

from ..errors import PisoError
from ._checks import as_float, as_str, validate
from .model import GalaxyCatalog

__all__ = ["GLADE_PLUS_COLUMNS", "read_glade_plus", "from_glade_columns", "looks_like_glade_plus"]

log = logging.getLogger("piso.catalogs")

#: The 40 GLADE+ columns, as named in the GLADE+ CSV header (0-based order).
GLADE_PLUS_COLUMNS = (
    "GLADE no", "PGC no", "GWGC name", "HyperLEDA name", "2MASS name", "WISExSCOS name",
    "SDSS-DR16Q name", "Object type flag", "RA", "DEC", "B", "B_err", "B flag", "B_Abs",
    "J", "J_err", "H", "H_err", "K", "K_err", "W1", "W1_err", "W2", "W2_err", "W1 flag",
    "B_J", "B_J err", "z_helio", "z_cmb", "z flag", "v_err", "z_err", "d_L", "d_L err",
    "dist flag", "M*", "M*_err", "M* flag", "Merger rate", "Merger rate error",
)  # fmt: skip

#: Columns piso reads: name -> 0-based index in GLADE+.txt.
USED = {
    "GLADE no": 0, "Object type flag": 7, "RA": 8, "DEC": 9, "B": 10, "K": 18,
    "z_cmb": 28, "d_L": 32, "dist flag": 34, "M*": 35, "M* flag": 37, "Merger rate": 38,
}  # fmt: skip
_TEXT = ("GLADE no", "Object type flag")
_NUMERIC = tuple(name for name in USED if name not in _TEXT)

#: GLADE+ gives M* in units of 1e10 Msun.
MASS_UNIT_MSUN = 1e10

_GZIP_MAGIC = b"\x1f\x8b"


def _is_gzip(path):
    with open(path, "rb") as f:
        return f.read(2) == _GZIP_MAGIC


def _open_text(path):
    return gzip.open(path, "rt") if _is_gzip(path) else open(path)


def looks_like_glade_plus(line):
    """Whether a text line looks like a GLADE+.txt row (no commas, type G/Q in field 8)."""
    if "," in line:
        return False
    fields = line.split()
    if len(fields) < 10 or fields[7] not in ("G", "Q"):
        return False
    try:
        float(fields[8]), float(fields[9])
    except ValueError:
        return False
    return True


def _read_arrow(path):
    """Fast path: pyarrow's CSV reader, single-space delimited. None if it cannot."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    with _open_text(path) as f:
        first = next((line for line in f if line.strip()), "")
    if len(first.rstrip("\r\n").split(" ")) != len(GLADE_PLUS_COLUMNS):
        return None  # not single-space separated: let the careful reader explain
    types = {f"f{i}": (pa.string() if name in _TEXT else pa.float64()) for name, i in USED.items()}
    try:
        stream = pa.input_stream(str(path), compression="gzip" if _is_gzip(path) else None)
        table = pacsv.read_csv(
            stream,
            read_options=pacsv.ReadOptions(autogenerate_column_names=True),
            parse_options=pacsv.ParseOptions(delimiter=" "),
            convert_options=pacsv.ConvertOptions(
                include_columns=list(types),
                column_types=types,
                null_values=["null"],
                strings_can_be_null=True,
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowException):
        return None
    return {
        name: (
            table[f"f{i}"].fill_null("").to_numpy(zero_copy_only=False).astype(str)
            if name in _TEXT
            else table[f"f{i}"].to_numpy(zero_copy_only=False).astype(np.float64)
        )
        for name, i in USED.items()
    }


def _read_python(path):
    """Careful path: line by line, any whitespace; errors name the line and column."""
    n_columns = len(GLADE_PLUS_COLUMNS)
    text = {name: [] for name in _TEXT}
    numbers = []
    numeric_index = [USED[name] for name in _NUMERIC]
    with _open_text(path) as f:
        for lineno, line in enumerate(f, 1):
            fields = line.split()
            if not fields:
                continue
            if len(fields) != n_columns:
                raise PisoError(
                    f"{path}: line {lineno} has {len(fields)} fields; a GLADE+ line has "
                    f"{n_columns} whitespace-separated fields ('null' for missing)"
                )
            for name in _TEXT:
                text[name].append(fields[USED[name]])
            try:
                numbers.append([np.nan if fields[i] == "null" else float(fields[i]) for i in numeric_index])
            except ValueError:
                for i in numeric_index:
                    if fields[i] != "null":
                        try:
                            float(fields[i])
                        except ValueError:
                            raise PisoError(
                                f"{path}: line {lineno}, column {i + 1} ({GLADE_PLUS_COLUMNS[i]}): "
                                f"cannot read {fields[i]!r} as a number"
                            ) from None
    values = np.array(numbers, dtype=np.float64).reshape(-1, len(_NUMERIC))
    out = {name: np.array(text[name], dtype=str) for name in _TEXT}
    out.update({name: values[:, k] for k, name in enumerate(_NUMERIC)})
    return out


def _flag(values):
    """Float flag column -> int8, -1 where missing."""
    return np.where(np.isfinite(values), values, -1).astype(np.int8)


def from_glade_columns(columns, *, source, drop_invalid=False, missing_distance="drop"):
    """Build a catalog from GLADE+ columns (names as in :data:`GLADE_PLUS_COLUMNS`).

    Parameters
    ----------
    columns : mapping
        At least the :data:`USED` columns, as arrays or table columns;
        looked up case-insensitively.
    source : str
        File name for messages.
    drop_invalid, missing_distance
        See :func:`piso.catalogs.read_catalog`.

    Returns
    -------
    GalaxyCatalog
        ``id`` = GLADE no; ``distance_mpc`` = d_L; ``mass_msun`` = M* x 1e10;
        ``mag_b`` = B; ``mag_k`` = K_s; no SFR. ``extra``: ``z_cmb``,
        ``dist_flag`` (int8: 0 none, 1 photo-z, 2 measured d_L, 3 spec-z; -1 missing),
        ``mass_flag`` (int8: 0 passive, 1 star-forming M/L; -1 missing) and
        ``merger_rate_log10_gyr`` (log10 BNS merger rate per Gyr).
    """
    lower = {str(key).lower(): key for key in columns}
    try:
        col = {name: columns[lower[name.lower()]] for name in USED}
    except KeyError as exc:
        raise PisoError(f"{source}: GLADE+ column {exc.args[0]!r} not found") from None
    ids = as_str(col["GLADE no"])
    kind = as_str(col["Object type flag"])
    num = {name: as_float(col[name], name=name, source=source) for name in _NUMERIC}

    catalog, galaxy, n_quasar, n_other = galaxies_from_columns(
        ids, kind, num["RA"], num["DEC"], num["d_L"], num["B"], num["K"], num["M*"], num["z_cmb"],
        num["dist flag"], num["M* flag"], num["Merger rate"], source)
    if n_quasar or n_other:
        log.info(
            "%s: dropped %d quasar(s) (object type Q)%s",
            source, n_quasar, f" and {n_other} row(s) of unknown object type" if n_other else "",
        )
    return validate(
        catalog,
        np.flatnonzero(galaxy),
        columns={"ra": "RA", "dec": "DEC", "distance": "d_L"},
        has_distance=True,
        drop_invalid=drop_invalid,
        missing_distance=missing_distance,
    )


def galaxies_from_columns(ids, kind, ra, dec, d_l, mag_b, mag_k, mass_1e10, z_cmb, dist_flag, mass_flag,
                          merger_rate, source, extra=None):
    """GLADE+ columns (in GLADE+ units) -> the galaxies (object type G) as a :class:`GalaxyCatalog`.

    Shared by the text reader and the catalog store. Returns the catalog, the
    mask of galaxy rows, and the numbers of quasars and of rows of other types.
    """
    galaxy = kind == "G"
    n_quasar = int((kind == "Q").sum())
    catalog = GalaxyCatalog(
        id=ids, ra_deg=ra, dec_deg=dec, distance_mpc=d_l, mag_b=mag_b, mag_k=mag_k,
        mass_msun=mass_1e10 * MASS_UNIT_MSUN, sfr_msun_yr=np.full(len(kind), np.nan),
        source=str(source), name="GLADE+",
        extra={"z_cmb": z_cmb, "dist_flag": _flag(dist_flag), "mass_flag": _flag(mass_flag),
               "merger_rate_log10_gyr": merger_rate, **(extra or {})},
    ).select(galaxy)
    return catalog, galaxy, n_quasar, int((~galaxy).sum()) - n_quasar


def read_glade_plus(path, *, drop_invalid=False, missing_distance="drop"):
    """Read the official GLADE+ text file (``GLADE+.txt``, optionally gzipped).

    Parameters
    ----------
    path : str or path-like
        The file: no header, 40 whitespace-separated columns, ``null`` for missing.
    drop_invalid : bool
        Drop rows with a bad position or distance (logged warning) instead of
        raising `PisoError`.
    missing_distance : {"drop", "keep"}
        Rows with no d_L (``dist flag`` 0, or null): drop with a logged warning
        (default) or keep with NaN distance.

    Returns
    -------
    GalaxyCatalog
        See :func:`from_glade_columns`.

    Raises
    ------
    PisoError
        Missing file; a line without 40 fields or with a non-number in a
        numeric column (the message gives the line number); bad values.

    Notes
    -----
    Only the 12 columns piso uses are parsed. A single-space-separated file
    (the GLADE+ distribution) goes through pyarrow's CSV reader (about 0.15 s
    per 10^5 rows); anything else, or a parse error, falls back to a
    line-by-line reader that reports the offending line.
    """
    path = Path(path)
    if path.is_dir():
        raise PisoError(f"{path}: is a folder, not a catalog file (nor a piso catalog store)")
    if not path.is_file():
        raise PisoError(f"{path}: no such catalog file")
    columns = _read_arrow(path)
    if columns is None:
        columns = _read_python(path)
    return from_glade_columns(
        columns, source=str(path), drop_invalid=drop_invalid, missing_distance=missing_distance
    )
