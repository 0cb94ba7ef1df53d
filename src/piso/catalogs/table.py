"""Any tabular galaxy catalog (ECSV, CSV, FITS, HDF5, Parquet) -> `GalaxyCatalog`."""

import gzip
import logging
import warnings
from pathlib import Path

import astropy.units as u
import numpy as np
from astropy.table import Table

from ..errors import PisoError
from ._checks import MISSING_DISTANCE_POLICIES, as_float, as_str, has_missing_str, validate
from .glade import from_glade_columns, looks_like_glade_plus, read_glade_plus
from .known import ALIASES, EXTRA_ALIASES, FIELDS, GROUPS, INDEX_NAMES, guess_name
from .model import GalaxyCatalog

__all__ = ["read_catalog", "parse_column_map", "luminosity_distance_mpc", "detect_format"]

log = logging.getLogger("piso.catalogs")

#: Above this many redshifts, d_L(z) is interpolated (cubic spline of d_L/z on
#: 4096 nodes, relative error < 1e-9) instead of evaluated one by one.
_EXACT_DISTANCE_MAX = 100_000

_FORMAT_ALIASES = {
    "glade+": "glade+", "glade": "glade+", "gladeplus": "glade+", "glade_plus": "glade+",
    "ecsv": "ascii.ecsv", "csv": "ascii.csv", "fits": "fits", "hdf5": "hdf5", "h5": "hdf5",
    "parquet": "parquet",
}  # fmt: skip


def parse_column_map(text):
    """Parse a command-line column mapping such as ``"ra=RAJ2000,dec=DEJ2000,id=PGC"``.

    Parameters
    ----------
    text : str
        Comma-separated ``field=column`` items. Fields are the keys of
        :data:`piso.catalogs.known.FIELDS` (``id, ra, dec, distance, redshift,
        mag_b, mag_k, mass, log_mass, sfr``). An empty column (``"distance="``)
        means "do not use this field" (turns off auto-detection for it).
        Column names may contain spaces but not ``,`` or ``=``.

    Returns
    -------
    dict
        Field -> column name (or None).

    Raises
    ------
    PisoError
        For an item without ``=``, an unknown field, or a field given twice.
    """
    mapping = {}
    for item in str(text).split(","):
        if not item.strip():
            continue
        key, sep, value = item.partition("=")
        if not sep:
            raise PisoError(f"--columns: {item.strip()!r} is not FIELD=COLUMN (e.g. 'ra=RAJ2000,dec=DEJ2000')")
        key = key.strip().lower().replace("-", "_")
        _check_field(key)
        if key in mapping:
            raise PisoError(f"--columns: field {key!r} given twice")
        mapping[key] = value.strip() or None
    return mapping


def _check_field(key):
    if key not in FIELDS:
        raise PisoError(f"--columns: unknown field {key!r}; fields are {', '.join(FIELDS)}")


def _cosmology(cosmology):
    from astropy.cosmology import Cosmology, realizations

    if isinstance(cosmology, Cosmology):
        return cosmology
    try:
        return getattr(realizations, str(cosmology))
    except AttributeError:
        raise PisoError(
            f"unknown cosmology {cosmology!r}; choose one of {', '.join(realizations.available)}"
        ) from None


def luminosity_distance_mpc(z, cosmology="Planck18"):
    """Luminosity distance in Mpc at redshift(s) ``z`` (vectorised).

    Parameters
    ----------
    z : array_like
        Redshifts; NaN gives NaN.
    cosmology : str or `~astropy.cosmology.Cosmology`
        An astropy realization name (default ``"Planck18"``) or instance.

    Returns
    -------
    ndarray
        d_L in Mpc. Up to 10^5 values are evaluated exactly by astropy; more
        are interpolated (relative error below 1e-9).
    """
    cosmo = _cosmology(cosmology)
    z = np.asarray(z, dtype=np.float64)
    out = np.full(z.shape, np.nan)
    ok = np.isfinite(z)
    if not ok.any():
        return out
    if ok.sum() <= _EXACT_DISTANCE_MAX:
        out[ok] = cosmo.luminosity_distance(z[ok]).to_value(u.Mpc)
        return out
    from scipy.interpolate import CubicSpline

    lo, hi = z[ok].min(), z[ok].max()
    nodes = np.linspace(lo, hi, 4096)
    nonzero = nodes != 0
    # d_L/z is smooth through z = 0 (-> c/H0), so spline that.
    ratio = np.empty_like(nodes)
    ratio[nonzero] = cosmo.luminosity_distance(nodes[nonzero]).to_value(u.Mpc) / nodes[nonzero]
    if not nonzero.all():
        ratio[~nonzero] = (cosmo.hubble_distance).to_value(u.Mpc)
    out[ok] = CubicSpline(nodes, ratio)(z[ok]) * z[ok]
    return out


def _head(path, n=4096):
    """The first ``n`` bytes of the file, decompressed if gzipped."""
    with open(path, "rb") as f:
        head = f.read(n)
    if head[:2] == b"\x1f\x8b":
        try:
            with gzip.open(path, "rb") as f:
                head = f.read(n)
        except OSError as exc:
            raise PisoError(f"{path}: unreadable gzip file ({exc})") from None
    return head


def detect_format(path, format=None):
    """The reader to use for ``path``: ``"glade+"`` or an astropy format name.

    Parameters
    ----------
    path : path-like
        The file.
    format : str, optional
        ``"glade+"``, ``"ecsv"``, ``"csv"``, ``"fits"``, ``"hdf5"``, ``"parquet"``,
        or any astropy `~astropy.table.Table.read` format; None to detect from
        the content (magic bytes, then the first text line).

    Returns
    -------
    str
    """
    if format is not None:
        return _FORMAT_ALIASES.get(format.lower(), format)
    head = _head(path)
    if not head.strip():
        raise PisoError(f"{path}: the file is empty")
    if head.startswith(b"SIMPLE"):
        return "fits"
    if head.startswith(b"\x89HDF\r\n\x1a\n"):
        return "hdf5"
    if head.startswith(b"PAR1"):
        return "parquet"
    text = head.decode("utf-8", "replace")
    first = next((line for line in text.splitlines() if line.strip()), "")
    if first.startswith("# %ECSV"):
        return "ascii.ecsv"
    if looks_like_glade_plus(first):
        return "glade+"
    if b"\0" in head:
        raise PisoError(f"{path}: unknown binary format; use FITS, HDF5, Parquet, ECSV, CSV or GLADE+ text")
    if "," in first:
        if path.name.lower().endswith(".ecsv"):
            log.info("%s: no ECSV header; reading it as plain CSV", path)
        return "ascii.csv"
    return "ascii"


def _read_parquet(path):
    """Parquet via pyarrow alone (astropy's reader needs pandas); units from astropy's metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from astropy.table import MaskedColumn, meta

    pa_table = pq.read_table(path)
    md = {k.decode(): v.decode() for k, v in (pa_table.schema.metadata or {}).items()}
    units = {}
    if "table_meta_yaml" in md:
        header = meta.get_header_from_yaml(md["table_meta_yaml"].split("\n"))
        units = {c["name"]: c["unit"] for c in header.get("datatype", []) if "unit" in c}
    table = Table()
    for name in pa_table.column_names:
        column = pa_table[name]
        mask = column.is_null().to_numpy(zero_copy_only=False)
        if pa.types.is_string(column.type) or pa.types.is_large_string(column.type):
            data = column.fill_null("").to_numpy(zero_copy_only=False).astype(str)
        else:
            data = column.to_numpy(zero_copy_only=False)
        table[name] = MaskedColumn(data, mask=mask, unit=units.get(name))
    return table


def _read_table(path, fmt):
    try:
        if fmt == "parquet":
            return _read_parquet(path)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*path= was not specified.*")
            return Table.read(path, format=fmt)
    except Exception as exc:  # astropy raises many kinds; report one line
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise PisoError(f"{path}: cannot read as {fmt} table: {reason}") from None


def _resolve(table, columns, source):
    """Field -> column name (or None) from the user's mapping, then known names."""
    names = table.colnames
    lower = {}
    for name in names:
        lower.setdefault(name.lower(), name)

    def find(field, col):
        if col in names:
            return col
        if col.lower() in lower:
            return lower[col.lower()]
        raise PisoError(
            f"{source}: column {col!r} (given for {field}) not found; columns are: {_list(names)}"
        )

    resolved = {field: (None if col is None else find(field, col)) for field, col in columns.items()}
    used = {col for col in resolved.values() if col is not None}
    skip = set(columns)
    for group in GROUPS:
        if skip & set(group):
            skip |= set(group)
    for field, aliases in ALIASES.items():
        if field in skip:
            continue
        for alias in aliases:
            col = lower.get(alias)
            if col is None or col in used:
                continue
            if field == "id" and has_missing_str(as_str(table[col])):
                continue  # an id column with gaps (e.g. PGC '<NA>') is no id
            resolved[field] = col
            used.add(col)
            break
    if "id" not in columns and "id" not in resolved and names[0].lower() in INDEX_NAMES:
        if not has_missing_str(as_str(table[names[0]])):
            resolved["id"] = names[0]  # a CSV's unnamed index column
    return resolved


def _list(names, limit=30):
    shown = ", ".join(repr(n) for n in names[:limit])
    return shown + (f", ... ({len(names)} in all)" if len(names) > limit else "")


def _values(table, col, unit, source, *, default_unit=None):
    """Column ``col`` as float64 in ``unit`` (the column's own unit is honoured)."""
    values = as_float(table[col], name=col, source=source)
    col_unit = getattr(table[col], "unit", None)
    if unit is None or col_unit is None or col_unit == u.dimensionless_unscaled:
        return values
    try:
        return (values * col_unit).to_value(unit)
    except u.UnitConversionError:
        raise PisoError(f"{source}: column {col!r} has unit {col_unit}, not convertible to {unit}") from None


def _mass(table, resolved, source):
    n = len(table)
    if resolved.get("mass"):
        col = resolved["mass"]
        unit = getattr(table[col], "unit", None)
        if isinstance(unit, u.DexUnit) or unit == u.dex:  # a log mass under the name "mass"
            mass = 10 ** as_float(table[col], name=col, source=source)
        else:
            mass = _values(table, col, u.solMass, source)
    elif resolved.get("log_mass"):
        col = resolved["log_mass"]
        mass = 10 ** as_float(table[col], name=col, source=source)
    else:
        return np.full(n, np.nan)
    with np.errstate(invalid="ignore"):
        sentinel = mass <= 1.0  # 0, negative, or log-mass sentinels such as 0 or -99
    if sentinel.any():
        log.info("%s: %d non-physical stellar mass(es) (<= 1 Msun) read as missing", source, sentinel.sum())
        mass[sentinel] = np.nan
    return mass


def read_catalog(
    path,
    columns=None,
    format=None,
    *,
    redshift_cosmology="Planck18",
    drop_invalid=False,
    missing_distance="drop",
    extra_columns=(),
    name=None,
):
    """Read a galaxy catalog from a file in any supported format.

    Parameters
    ----------
    path : str or path-like
        The catalog file.
    columns : dict or str, optional
        Field -> column name, overriding auto-detection (a str is parsed with
        :func:`parse_column_map`). Fields: ``id, ra, dec, distance, redshift,
        mag_b, mag_k, mass, log_mass, sfr``. Unmapped fields are looked up
        among well-known names (:mod:`piso.catalogs.known`), case-insensitively.
    format : str, optional
        Force a format (see :func:`detect_format`); default: detect it.
        GLADE+ native text goes to :func:`read_glade_plus`, and a table
        with the 40 GLADE+ columns as header is read with the same rules.
    redshift_cosmology : str or `~astropy.cosmology.Cosmology`
        Converts a redshift column to luminosity distance when the file has no
        distance column.
    drop_invalid : bool
        Rows with RA outside [0, 360) deg, Dec outside [-90, 90] deg, a missing
        position, or a zero/negative/infinite distance (or redshift) make the
        read fail with `PisoError` (default); True drops them with a logged
        warning instead.
    missing_distance : {"drop", "keep"}
        Rows with an empty distance, in a file that has a distance column:
        dropped with a logged warning giving the count (default; a 3D plan
        cannot weight a galaxy without distance), or kept with NaN. A file
        with no distance column at all keeps every row with NaN distance.
    extra_columns : sequence of str
        More columns to keep in ``GalaxyCatalog.extra`` (under their own names).
    name : str, optional
        Short catalog name; default recognised from the columns, else the file stem.

    Returns
    -------
    GalaxyCatalog

    Raises
    ------
    PisoError
        For a missing or unreadable file, a mapped column that does not exist,
        no RA/Dec column, or invalid values (see ``drop_invalid``).
    """
    path = Path(path)
    source = str(path)
    if path.is_dir():
        raise PisoError(f"{path}: is a folder, not a catalog file (nor a piso catalog store)")
    if not path.is_file():
        raise PisoError(f"{path}: no such catalog file")
    if missing_distance not in MISSING_DISTANCE_POLICIES:
        raise PisoError(f"missing_distance must be one of {MISSING_DISTANCE_POLICIES}, not {missing_distance!r}")
    if isinstance(columns, str):
        columns = parse_column_map(columns)
    columns = {str(k).lower(): v for k, v in (columns or {}).items()}
    for key in columns:
        _check_field(key)

    fmt = detect_format(path, format)
    options = dict(drop_invalid=drop_invalid, missing_distance=missing_distance)
    if fmt == "glade+":
        if columns:
            raise PisoError(f"{path}: GLADE+ text has a fixed column layout; a column mapping does not apply")
        catalog = read_glade_plus(path, **options)
        return _renamed(catalog, name)

    table = _read_table(path, fmt)
    if len(table.colnames) == 0 or len(table) == 0:
        raise PisoError(f"{path}: the table has no rows")
    if not columns and guess_name(table.colnames) == "GLADE+":
        catalog = from_glade_columns({c: table[c] for c in table.colnames}, source=source, **options)
        return _renamed(catalog, name)

    resolved = _resolve(table, columns, source)
    if not (resolved.get("ra") and resolved.get("dec")):
        raise PisoError(
            f"{path}: no RA/Dec column found among {_list(table.colnames)}; "
            "name them with --columns, e.g. --columns ra=RAJ2000,dec=DEJ2000"
        )
    n = len(table)
    nan = np.full(n, np.nan)

    def get(field, unit=None):
        col = resolved.get(field)
        return nan.copy() if col is None else _values(table, col, unit, source)

    extra = {}
    distance = get("distance", u.Mpc)
    has_distance = resolved.get("distance") is not None
    if resolved.get("redshift"):
        z = get("redshift")
        extra["z"] = z
        if not has_distance:
            distance = _distance_from_redshift(z, resolved["redshift"], table, resolved, source,
                                               redshift_cosmology, drop_invalid)
            has_distance = True
    if resolved.get("id"):
        ids = as_str(table[resolved["id"]])
    else:
        ids = np.arange(1, n + 1).astype(str)  # row numbers, counted from 1
    lower = {c.lower(): c for c in table.colnames}
    for alias, key in EXTRA_ALIASES.items():
        if alias in lower and key not in extra:
            extra[key] = as_float(table[lower[alias]], name=lower[alias], source=source)
    for col in extra_columns:
        if col not in table.colnames:
            raise PisoError(f"{path}: extra column {col!r} not found; columns are: {_list(table.colnames)}")
        data = table[col]
        extra[col] = as_str(data) if np.asarray(data).dtype.kind in "SUO" else as_float(data, name=col, source=source)

    catalog = GalaxyCatalog(
        id=ids,
        ra_deg=get("ra", u.deg),
        dec_deg=get("dec", u.deg),
        distance_mpc=distance,
        mag_b=get("mag_b"),
        mag_k=get("mag_k"),
        mass_msun=_mass(table, resolved, source),
        sfr_msun_yr=get("sfr", u.solMass / u.yr),
        source=source,
        name=name or guess_name(table.colnames, default=table.meta.get("name") or path.name.split(".")[0]),
        extra=extra,
    )
    log.debug("%s: columns used %s", source, {k: v for k, v in resolved.items() if v})
    return validate(catalog, np.arange(n), columns=resolved, has_distance=has_distance, **options)


def _distance_from_redshift(z, col, table, resolved, source, cosmology, drop_invalid):
    """d_L from a redshift column; non-positive or infinite z is invalid."""
    with np.errstate(invalid="ignore"):
        bad = ~np.isnan(z) & ~(np.isfinite(z) & (z > 0))
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        row_id = str(as_str(table[resolved["id"]])[first]) if resolved.get("id") else str(first + 1)
        message = (
            f"{source}: {int(bad.sum())} row(s) with a zero, negative or infinite redshift "
            f"(column {col!r}); first at row {first + 1} (id {row_id!r}): z={float(z[first])!r}"
        )
        if not drop_invalid:
            raise PisoError(message + "; map a distance column or pass drop_invalid=True (--drop-invalid)")
        log.warning("%s; their distances are treated as missing", message)
        z = np.where(bad, np.nan, z)
    return luminosity_distance_mpc(z, cosmology)


def _renamed(catalog, name):
    if name:
        catalog.name = name
    return catalog
