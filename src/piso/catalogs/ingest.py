"""Streaming, resumable ingest of GLADE+ (or any catalog table) into a catalog store.

The ingest runs in three steps, each of which a rerun resumes:

1. *scan*: the input is read in chunks of about ``chunk_rows`` lines; each chunk is
   parsed, validated with the rules of :func:`piso.catalogs.read_glade_plus`,
   sorted by ``_healpix_29`` and written as an Arrow IPC shard in ``.ingest/shards``
   (one record batch per order-3 pixel). The journal ``.ingest/journal.json``
   records, after each shard is safely on disk, the byte offset and line number
   where the next chunk starts, and that chunk's counts of dropped rows.
2. *align*: the per-chunk galaxy counts at order :data:`SKYMAP_ORDER` are summed
   and the sky is cut into HATS partitions: the coarsest NESTED pixels holding at
   most ``max_rows`` galaxies (or every pixel at a fixed ``order``).
3. *reduce*: each partition's rows are gathered from the shards, sorted by
   ``(distance, _healpix_29, _row)`` (layout 2; layout 1 sorted by ``(_healpix_29, _row)``)
   and written as ``dataset/Norder=K/Dir=D/Npix=P.parquet`` in row groups of
   :data:`ROW_GROUP_ROWS` rows (temp file, then rename), so that each row group is a
   distance slab whose min/max statistics let a query skip it. Then ``_metadata``, ``partition_info.csv``,
   ``hats.properties``, the manifest, and last of all ``_COMPLETE``.

Memory is bounded by one chunk (about 0.5 GB at the default 500 000 lines) plus one
partition, whatever the input size.
"""

import gzip
import json
import logging
import os
import shutil
import sys
import time
import zlib
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from ..errors import PisoError
from . import _layout as L
from ._checks import as_str, validate
from .glade import GLADE_PLUS_COLUMNS, _is_gzip, galaxies_from_columns

__all__ = ["StoreInfo", "ingest"]

log = logging.getLogger("piso.catalogs")

DEFAULT_CHUNK_ROWS = 500_000
"""Lines (rows) per ingest chunk: bounds the memory of the scan."""

DEFAULT_MAX_ROWS = 200_000
"""Largest partition of an adaptive (HATS-like) layout, in galaxies."""

ROW_GROUP_ROWS = 4096
"""Parquet row-group size: the unit read by a query inside a partition file. Rows are
sorted by distance, so a row group is a distance slab of this many galaxies."""

SHARD_ORDER = 3
"""HEALPix order of the record batches in a scan shard."""

MAX_ORDER = 10
"""Finest partition order allowed."""

_EXAMPLES = 20  # bad-line examples kept per chunk and in the summary

#: GLADE+ columns the store keeps: column -> 0-based index in GLADE+.txt.
GLADE_COLUMNS = {
    "id": 0, "type": 7, "ra": 8, "dec": 9, "mag_b": 10, "mag_k": 18, "mag_w1": 20,
    "z_cmb": 28, "distance": 32, "distance_err": 33, "dist_flag": 34, "mass": 35,
    "mass_flag": 37, "merger_rate_log10_gyr": 38,
}  # fmt: skip
_TEXT = ("id", "type")
#: Extras a query returns for GLADE+, as :func:`read_glade_plus` gives them.
GLADE_EXTRA = ("z_cmb", "dist_flag", "mass_flag", "merger_rate_log10_gyr")
_ARROW_TYPES = {f"f{i}": (pa.string() if name in _TEXT else pa.float64()) for name, i in GLADE_COLUMNS.items()}
_NAMES = [f"f{i}" for i in range(len(GLADE_PLUS_COLUMNS))]


@dataclass
class StoreInfo:
    """What an ingest did."""

    path: Path
    """The store directory."""

    rows: int
    """Galaxies stored."""

    partitions: int
    """Partition files written."""

    lines: int
    """Data rows (non-empty lines) read from the input."""

    dropped: dict = field(default_factory=dict)
    """Rows not stored, by reason: ``bad_lines``, ``quasars``, ``other_type``,
    ``invalid`` (bad position or distance), ``no_distance``."""

    bad_lines: list = field(default_factory=list)
    """The first bad lines, as ``"line N: reason"``."""

    notes: list = field(default_factory=list)
    """The first messages about dropped invalid values."""

    chunks: int = 0
    """Chunks the input was read in."""

    resumed_chunks: int = 0
    """Chunks done by an earlier, interrupted run and not read again."""

    seconds: float = 0.0
    """Wall time of this run (s)."""

    size_bytes: int = 0
    """Size of the store on disk (bytes)."""

    def summary(self):
        """One line: rows kept and every reason rows were dropped."""
        reasons = {
            "bad_lines": "bad lines", "quasars": "quasars", "other_type": "of unknown object type",
            "invalid": "with a bad position or distance", "no_distance": "without distance",
        }  # fmt: skip
        dropped = ", ".join(f"{n} {reasons.get(k, k)}" for k, n in self.dropped.items() if n)
        text = f"{self.path}: {self.rows} galaxies from {self.lines} rows in {self.partitions} partitions"
        return text + (f"; dropped {dropped}" if dropped else "; nothing dropped")


# ------------------------------------------------------------------ parsing


def _arrow_parse(data):
    return pacsv.read_csv(
        pa.BufferReader(data),
        read_options=pacsv.ReadOptions(column_names=_NAMES),
        parse_options=pacsv.ParseOptions(delimiter=" "),
        convert_options=pacsv.ConvertOptions(
            include_columns=list(_ARROW_TYPES), column_types=_ARROW_TYPES,
            null_values=["null"], strings_can_be_null=True,
        ),
    )  # fmt: skip


def _line_numbers(data, first_line):
    """Line numbers of the non-empty lines of ``data`` (whose first line is ``first_line``)."""
    if not (data.startswith(b"\n") or b"\n\n" in data):
        n = data.count(b"\n") + (0 if data.endswith(b"\n") or not data else 1)
        return first_line + np.arange(n, dtype=np.int64)
    newline = np.flatnonzero(np.frombuffer(data, np.uint8) == 10)
    starts = np.concatenate([[0], newline + 1])
    ends = np.concatenate([newline, [len(data)]])
    return first_line + np.flatnonzero(ends > starts).astype(np.int64)


def _careful_parse(data, first_line, source):
    """Line by line: find the bad lines, then parse the good ones with pyarrow."""
    numeric = [(name, i) for name, i in GLADE_COLUMNS.items() if name not in _TEXT]
    n_columns = len(GLADE_PLUS_COLUMNS)
    good, lines, bad = [], [], []
    for j, raw in enumerate(data.split(b"\n")):
        fields = raw.split()
        if not fields:
            continue
        lineno = first_line + j
        if len(fields) != n_columns:
            bad.append((lineno, f"{len(fields)} fields; a GLADE+ line has {n_columns}"))
            continue
        for name, i in numeric:
            value = fields[i]
            if value == b"null":
                continue
            try:
                float(value)
            except ValueError:
                text = value.decode("utf-8", "replace")
                bad.append((lineno, f"column {i + 1} ({GLADE_PLUS_COLUMNS[i]}): cannot read {text!r} as a number"))
                break
        else:
            good.append(b" ".join(fields))
            lines.append(lineno)
    if not good:
        return None, np.zeros(0, np.int64), bad
    try:
        table = _arrow_parse(b"\n".join(good))
    except pa.ArrowException as exc:
        last = first_line + data.count(b"\n")
        raise PisoError(f"{source}: lines {first_line}-{last}: cannot parse ({exc})") from None
    return table, np.asarray(lines, np.int64), bad


def _parse_glade_block(data, first_line, source):
    """Parse whole GLADE+ lines.

    Returns
    -------
    columns : dict of ndarray
        The :data:`GLADE_COLUMNS`, str or float64 (NaN for ``null``).
    lines : ndarray of int64
        Line number of each row.
    bad : list of (int, str)
        Lines skipped and why.
    """
    table = lines = None
    bad = []
    try:
        table = _arrow_parse(data)
        lines = _line_numbers(data, first_line)
        if len(lines) != table.num_rows:
            table = None
    except pa.ArrowException:
        table = None
    if table is None:  # a bad line, odd whitespace or blank lines: go carefully
        table, lines, bad = _careful_parse(data, first_line, source)
    columns = {}
    for name, i in GLADE_COLUMNS.items():
        if table is None:
            columns[name] = np.zeros(0, str if name in _TEXT else np.float64)
        elif name in _TEXT:
            columns[name] = table[f"f{i}"].fill_null("").to_numpy(zero_copy_only=False).astype(str)
        else:
            columns[name] = table[f"f{i}"].to_numpy(zero_copy_only=False).astype(np.float64)
    return columns, lines, bad


@contextmanager
def _captured(logger):
    """Collect (instead of printing) the logger's messages inside the block."""
    messages = []

    class _Filter(logging.Filter):
        def filter(self, record):
            messages.append(record.getMessage())
            return False

    flt = _Filter()
    logger.addFilter(flt)
    try:
        yield messages
    finally:
        logger.removeFilter(flt)


def _glade_catalog(columns, lines, source):
    """GLADE+ rows -> galaxies, with the rules of :func:`piso.catalogs.glade.from_glade_columns`.

    Returns the catalog (with extras ``distance_err``, ``mag_w1``, ``_row``), the
    counts of dropped rows and the validation messages.
    """
    c = columns
    catalog, galaxy, n_quasar, n_other = galaxies_from_columns(
        as_str(c["id"]), as_str(c["type"]), c["ra"], c["dec"], c["distance"], c["mag_b"], c["mag_k"],
        c["mass"], c["z_cmb"], c["dist_flag"], c["mass_flag"], c["merger_rate_log10_gyr"], source,
        extra={"distance_err": c["distance_err"], "mag_w1": c["mag_w1"], L.ROW_COLUMN: lines})
    with _captured(log) as notes:
        valid = validate(
            catalog, lines[galaxy] - 1, columns={"ra": "RA", "dec": "DEC", "distance": "d_L"},
            has_distance=True, drop_invalid=True, missing_distance="keep",
        )  # fmt: skip
    missing = np.isnan(valid.distance_mpc)
    counts = {
        "quasars": n_quasar,
        "other_type": n_other,
        "invalid": len(catalog) - len(valid),
        "no_distance": int(missing.sum()),
    }
    if missing.any():
        valid = valid.select(~missing)
    notes = [m.replace("; dropped", "").replace(" at row ", " at line ") for m in notes]
    return valid, counts, notes


# ------------------------------------------------------------------ shards


def _arrow_array(values):
    values = np.asarray(values)
    if values.dtype.kind in "SUO":
        return pa.array(as_str(values))
    if values.dtype.kind == "f":
        return pa.array(values.astype(np.float64), from_pandas=True)  # NaN -> null
    return pa.array(values)


def _to_batch(catalog, rows):
    """The catalog as one record batch sorted by ``(_healpix_29, _row)``, units in field metadata."""
    index = L.healpix_29(catalog.ra_deg, catalog.dec_deg)
    order = np.lexsort((rows, index))
    names, arrays, fields = [L.INDEX_COLUMN], [pa.array(index[order])], []
    for name, _ in L.CORE:
        names.append(name)
        arrays.append(_arrow_array(getattr(catalog, L.CORE_FIELDS[name])[order]))
    for name, values in catalog.extra.items():
        names.append(name)
        arrays.append(_arrow_array(values[order]))
    names.append(L.ROW_COLUMN)
    arrays.append(pa.array(np.asarray(rows, np.int64)[order]))
    units = dict(L.CORE) | L.EXTRA_UNITS
    for name, array in zip(names, arrays):
        unit = units.get(name)
        fields.append(pa.field(name, array.type, metadata={"unit": unit} if unit else None))
    return pa.RecordBatch.from_arrays(arrays, schema=pa.schema(fields)), index[order]


def _write_shard(path, batch, index):
    """Write a sorted batch as an IPC file, one record batch per order-3 pixel.

    Returns the order-3 pixel of each record batch.
    """
    pix = index >> 2 * (L.INDEX_ORDER - SHARD_ORDER)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(pix)) + 1])
    stops = np.append(starts[1:], len(pix))
    tmp = path.with_name(path.name + ".tmp")
    options = pa.ipc.IpcWriteOptions(compression="lz4")
    with pa.OSFile(str(tmp), "wb") as sink, pa.ipc.new_file(sink, batch.schema, options=options) as writer:
        for a, b in zip(starts, stops):
            writer.write_batch(batch.slice(int(a), int(b - a)))
    os.replace(tmp, path)
    return pix[starts].tolist()


def _counts_at(index, order):
    """Sparse galaxy counts (pixels, counts) at ``order`` of a sorted ``_healpix_29`` array."""
    pix = index >> 2 * (L.INDEX_ORDER - order)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(pix)) + 1]) if pix.size else np.zeros(0, int)
    return pix[starts], np.diff(np.append(starts, pix.size))


# ------------------------------------------------------------------ journal


def _now():
    return datetime.now(UTC).isoformat(timespec="seconds")


def _save(work, journal):
    L.atomic_write(work / L.JOURNAL, json.dumps(journal))


def _load(work):
    path = work / L.JOURNAL
    if not path.is_file():
        return None
    try:
        journal = json.loads(path.read_text())
        if not isinstance(journal, dict) or not isinstance(journal.get("chunks"), list):
            raise ValueError("not an ingest journal")
        return journal
    except (OSError, ValueError) as exc:  # ours, and only a record of work: start over
        log.warning("%s: unreadable ingest journal (%s); starting the ingest over", path,
                    " ".join(str(exc).split()))
        return {"corrupt": True}


def _clear(out):
    """Remove a store's own files (never anything else in the folder)."""
    for name in (L.COMPLETE, L.MANIFEST, L.PROPERTIES, L.PARTITION_INFO, L.SKYMAP):
        (out / name).unlink(missing_ok=True)  # _COMPLETE goes first
    for name in (L.DATASET, L.WORK):
        shutil.rmtree(out / name, ignore_errors=True)


def _progress(progress, **kwargs):
    try:
        from tqdm import tqdm
    except ImportError:  # tqdm is optional
        tqdm = None
    if not progress or tqdm is None:
        class _Null:
            n = 0

            def update(self, k=1):
                self.n += k

            def close(self):
                pass

        return _Null()
    return tqdm(file=sys.stderr, dynamic_ncols=True, leave=False, **kwargs)


# ------------------------------------------------------------------ scan


class _Run:
    """The state of one ingest run: paths, journal, options."""

    def __init__(self, source, out, journal, progress):
        self.source, self.out, self.journal, self.progress = source, out, journal, progress
        self.work = out / L.WORK
        self.shards = self.work / "shards"
        self.started = time.perf_counter()
        self.elapsed_before = journal.get("elapsed", 0.0)

    def save(self):
        self.journal["elapsed"] = self.elapsed_before + time.perf_counter() - self.started
        _save(self.work, self.journal)

    def commit_chunk(self, record, catalog, rows, *, next_offset, next_line):
        """Write the chunk's shard and counts, then record it in the journal."""
        k = len(self.journal["chunks"])
        record["index"] = k
        record["rows"] = len(catalog)
        if len(catalog):
            batch, index = _to_batch(catalog, rows)
            name = f"chunk-{k:05d}.arrow"
            record["shard"] = name
            record["pixels"] = _write_shard(self.shards / name, batch, index)
            pix, counts = _counts_at(index, self.journal["hist_order"])
            tmp = self.shards / f"chunk-{k:05d}.counts.tmp.npy"
            np.save(tmp, np.stack([pix, counts]))
            os.replace(tmp, self.shards / f"chunk-{k:05d}.counts.npy")
            distance = catalog.distance_mpc[np.isfinite(catalog.distance_mpc)]
            if distance.size:
                record["distance_range"] = [float(distance.min()), float(distance.max())]
        self.journal["chunks"].append(record)
        self.journal["next"] = {"offset": next_offset, "line": next_line}
        self.save()


def _mean_line_bytes(stream, n=1 << 16):
    head = stream.read(n)
    stream.seek(0)
    lines = head.count(b"\n")
    return max(len(head) / max(lines, 1), 16.0)


def _scan_glade(run, chunk_rows):
    source = run.source
    nxt = run.journal["next"]
    offset, line = int(nxt["offset"]), int(nxt["line"])
    with open(source, "rb") as raw:
        stream = gzip.GzipFile(fileobj=raw, mode="rb") if _is_gzip(source) else raw
        block = max(1024, int(chunk_rows * _mean_line_bytes(stream)))
        stream.seek(offset)  # gzip: decompresses up to there, parses nothing
        bar = _progress(run.progress, total=os.path.getsize(source), initial=raw.tell(), unit="B",
                        unit_scale=True, desc="piso: ingest (read)")
        carry = b""
        while True:
            try:
                data = stream.read(block)
            except (EOFError, OSError, zlib.error) as exc:
                raise PisoError(f"{source}: truncated or corrupt gzip file near byte {raw.tell()} "
                                f"({' '.join(str(exc).split())})") from None
            buf = carry + data
            if data:
                cut = buf.rfind(b"\n") + 1
                if cut == 0:  # a line longer than the block: read on
                    carry = buf
                    continue
                chunk, carry = buf[:cut], buf[cut:]
            else:
                chunk, carry = buf, b""  # the last line may lack a newline
            if chunk:
                n_lines = chunk.count(b"\n") + (0 if chunk.endswith(b"\n") else 1)
                columns, lines, bad = _parse_glade_block(chunk, line + 1, source)
                catalog, counts, notes = _glade_catalog(columns, lines, source)
                rows = catalog.extra.pop(L.ROW_COLUMN)
                counts = {"lines": len(lines) + len(bad), "bad_lines": len(bad)} | counts
                record = {
                    "start": offset, "end": offset + len(chunk), "first_line": line + 1,
                    "counts": counts, "bad": [f"line {n}: {why}" for n, why in bad[:_EXAMPLES]],
                    "notes": notes[:_EXAMPLES],
                }  # fmt: skip
                offset += len(chunk)
                line += n_lines
                run.commit_chunk(record, catalog, rows, next_offset=offset, next_line=line)
            bar.update(raw.tell() - bar.n)
            if not data:
                break
        bar.close()


def _scan_table(run, chunk_rows, columns, format):
    from .table import read_catalog

    catalog = read_catalog(run.source, columns=columns, format=format, drop_invalid=True)
    run.journal["name"] = catalog.name
    run.journal["extra"] = list(catalog.extra)
    start = int(run.journal["next"]["offset"])
    bar = _progress(run.progress, total=len(catalog), initial=start, unit="rows", desc="piso: ingest (rows)")
    for a in range(start, len(catalog), chunk_rows):
        b = min(a + chunk_rows, len(catalog))
        part = catalog.select(slice(a, b))
        record = {"start": a, "end": b, "first_line": a + 1,
                  "counts": {"lines": b - a, "bad_lines": 0}, "bad": [], "notes": []}
        run.commit_chunk(record, part, np.arange(a + 1, b + 1), next_offset=b, next_line=b)
        bar.update(b - a)
    bar.close()


# ------------------------------------------------------------------ align and reduce


def _total_counts(run):
    order = run.journal["hist_order"]
    total = np.zeros(12 * 4**order, np.int64)
    for record in run.journal["chunks"]:
        if record["rows"]:
            pix, counts = np.load(run.shards / record["shard"].replace(".arrow", ".counts.npy"))
            total[pix] += counts
    return total


def _partitions(total, hist_order, order, max_rows):
    """HATS partitions ``[[order, pixel, rows], ...]`` sorted by position on the index.

    With ``order`` given, every non-empty pixel at that order; otherwise the
    coarsest pixels holding at most ``max_rows`` galaxies (never finer than
    ``hist_order``).
    """
    parts = []
    split = None
    for o in range(hist_order + 1) if order is None else [order]:
        counts = total.reshape(-1, 4 ** (hist_order - o)).sum(axis=1)
        pix = np.flatnonzero(counts)
        if split is not None:
            pix = pix[np.isin(pix >> 2, split)]
        accept = (counts[pix] <= max_rows) | (o == hist_order) | (order is not None)
        parts += [[o, int(p), int(counts[p])] for p in pix[accept]]
        split = pix[~accept]
        if split.size == 0:
            break
    parts.sort(key=lambda part: part[1] << 2 * (L.INDEX_ORDER - part[0]))
    return parts


def _reduce(run):
    journal = run.journal
    parts = journal["partitions"]
    dataset = run.out / L.DATASET
    chunks = [c for c in journal["chunks"] if c["rows"]]
    files = [pa.OSFile(str(run.shards / c["shard"])) for c in chunks]
    readers = [pa.ipc.open_file(f) for f in files]
    where = [{pix: i for i, pix in enumerate(c["pixels"])} for c in chunks]
    cache = [(None, None)] * len(chunks)  # per shard: (order-3 pixel, batch) last read
    bar = _progress(run.progress, total=len(parts), initial=journal["reduced"], unit="files",
                    desc="piso: ingest (write)")
    try:
        for k in range(journal["reduced"], len(parts)):
            o, p, n = parts[k]
            lo, hi = L.pixel_ranges(o, p)
            if o <= SHARD_ORDER:
                wanted = range(p << 2 * (SHARD_ORDER - o), (p + 1) << 2 * (SHARD_ORDER - o))
            else:
                wanted = [p >> 2 * (o - SHARD_ORDER)]
            pieces = []
            for s, reader in enumerate(readers):
                for q in wanted:
                    i = where[s].get(q)
                    if i is None:
                        continue
                    if cache[s][0] == q:
                        batch = cache[s][1]
                    else:
                        batch = reader.get_batch(i)
                        cache[s] = (q, batch) if o > SHARD_ORDER else (None, None)
                    if o > SHARD_ORDER:  # a slice of the order-3 batch
                        index = batch.column(0).to_numpy()
                        a, b = np.searchsorted(index, [lo, hi])
                        batch = batch.slice(int(a), int(b - a))
                    if batch.num_rows:
                        pieces.append(batch)
            table = pa.Table.from_batches(pieces)
            if table.num_rows != n:
                raise RuntimeError(f"partition {o}/{p}: {table.num_rows} rows gathered, {n} counted")
            path = dataset / L.partition_path(o, p)
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.tmp")
            _write_partition(table, tmp, journal["identity"]["layout"], journal["identity"]["row_group_rows"])
            os.replace(tmp, path)
            journal["reduced"] = k + 1
            run.save()
            bar.update(1)
    finally:
        bar.close()
        for f in files:
            f.close()


def _write_partition(table, path, layout, row_group_rows):
    """Sort a partition's rows for its layout and write them as Parquet.

    Layout 2: by ``(distance, _healpix_29, _row)`` (rows without distance last), so
    each row group of ``row_group_rows`` rows is a distance slab; statistics are
    written for the columns a query prunes on. Layout 1: by ``(_healpix_29, _row)``.
    """
    names = (["distance"] if layout >= 2 else []) + [L.INDEX_COLUMN, L.ROW_COLUMN]
    # numpy sorts NaN (a null distance) last; np.lexsort sorts by its last key first
    table = table.take(np.lexsort([table[name].to_numpy() for name in reversed(names)]))
    pq.write_table(
        table, path, row_group_size=row_group_rows, compression="zstd",
        sorting_columns=[pq.SortingColumn(table.schema.get_field_index(n), nulls_first=False) for n in names],
        write_statistics=names if layout >= 2 else True,
    )  # fmt: skip


# ------------------------------------------------------------------ finish


def _properties(manifest, parts, size):
    area = sum(4.0**-o / 12 for o, _, _ in parts)
    orders = [o for o, _, _ in parts]
    lines = {
        "obs_collection": manifest["name"].replace(" ", "_"),
        "dataproduct_type": "object",
        "hats_nrows": manifest["rows"],
        "hats_col_ra": "ra",
        "hats_col_dec": "dec",
        "hats_col_healpix": L.INDEX_COLUMN,
        "hats_col_healpix_order": L.INDEX_ORDER,
        "hats_npix_suffix": ".parquet",
        "hats_max_rows": max(n for _, _, n in parts),
        "hats_order": max(orders),
        "hats_skymap_order": L.SKYMAP_ORDER,
        "moc_sky_fraction": f"{area:.5f}",
        "hats_estsize": size // 1024,
        "hats_builder": f"piso {manifest['piso_version']}",
        "hats_creation_date": manifest["created"],
        "hats_version": "v1.0",
        "obs_regime": "Optical",
        "prov_progenitor": Path(manifest["source"]).name,
    }
    return "".join(f"{k}={v}\n" for k, v in lines.items())


def _finish(run, total):
    from .. import __version__

    journal, out = run.journal, run.out
    parts = journal["partitions"]
    dataset = out / L.DATASET
    metadata = None
    for o, p, _ in parts:
        rel = L.partition_path(o, p)
        md = pq.read_metadata(dataset / rel)
        md.set_file_path(rel)
        if metadata is None:
            metadata = md
        else:
            metadata.append_row_groups(md)
    schema = pq.read_schema(dataset / L.partition_path(*parts[0][:2]))
    tmp = dataset / "._metadata.tmp"
    metadata.write_metadata_file(str(tmp))
    os.replace(tmp, dataset / "_metadata")
    tmp = dataset / "._common_metadata.tmp"
    pq.write_metadata(schema, str(tmp))
    os.replace(tmp, dataset / "_common_metadata")
    L.atomic_write(out / L.PARTITION_INFO, "Norder,Npix\n" + "".join(f"{o},{p}\n" for o, p, _ in parts))
    _write_skymap(out / L.SKYMAP, total, journal["hist_order"])

    counts = {}
    for record in journal["chunks"]:
        for key, n in record["counts"].items():
            counts[key] = counts.get(key, 0) + n
    ranges = [r["distance_range"] for r in journal["chunks"] if "distance_range" in r]
    skymap = total.reshape(-1, 4 ** (journal["hist_order"] - L.SKYMAP_ORDER)).sum(axis=1)
    units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in schema}
    manifest = {
        "format": L.FORMAT_NAME,
        "format_version": journal["identity"]["layout"],
        "name": journal["name"],
        "source": journal["identity"]["path"],
        "source_kind": journal["identity"]["kind"],
        "source_bytes": journal["identity"]["size"],
        "created": _now(),
        "piso_version": __version__,
        "rows": int(total.sum()),
        "columns": units,
        "extra": journal["extra"],
        "index_column": L.INDEX_COLUMN,
        "partitioning": {"order": journal["identity"]["order"], "max_rows": journal["identity"]["max_rows"]},
        "partitions": parts,
        "row_order": (["distance"] if journal["identity"]["layout"] >= 2 else []) + [L.INDEX_COLUMN, L.ROW_COLUMN],
        "row_group_rows": journal["identity"]["row_group_rows"],
        "distance_range_mpc": [min(r[0] for r in ranges), max(r[1] for r in ranges)] if ranges else None,
        "sky_fraction": float(np.count_nonzero(skymap) / skymap.size),
        "sky_fraction_order": L.SKYMAP_ORDER,
        "counts": counts,
        "bad_lines": [b for r in journal["chunks"] for b in r["bad"]][:_EXAMPLES],
        "notes": [m for r in journal["chunks"] for m in r["notes"]][:_EXAMPLES],
        "chunks": len(journal["chunks"]),
        "ingest_seconds": round(journal.get("elapsed", 0.0), 2),
    }
    L.atomic_write(out / L.MANIFEST, json.dumps(manifest, indent=1))
    size = sum(f.stat().st_size for f in dataset.rglob("*") if f.is_file())
    L.atomic_write(out / L.PROPERTIES, _properties(manifest, parts, size))
    L.atomic_write(out / L.COMPLETE, f"{manifest['created']}\n")  # last: the store is complete
    shutil.rmtree(run.work, ignore_errors=True)
    return manifest


def _write_skymap(path, total, order):
    """Galaxy counts per NESTED pixel at :data:`SKYMAP_ORDER`, as a HEALPix FITS map."""
    from astropy.io import fits

    counts = total.reshape(-1, 4 ** (order - L.SKYMAP_ORDER)).sum(axis=1)
    hdu = fits.BinTableHDU.from_columns([fits.Column(name="VALUE", format="K", array=counts)])
    hdu.header.update(PIXTYPE="HEALPIX", ORDERING="NESTED", NSIDE=1 << L.SKYMAP_ORDER,
                      INDXSCHM="IMPLICIT", FIRSTPIX=0, LASTPIX=counts.size - 1, OBJECT="FULLSKY")
    tmp = path.with_name(f".{path.name}.tmp")
    hdu.writeto(tmp, overwrite=True)
    os.replace(tmp, path)


def _identity(source, kind, order, max_rows, chunk_rows, columns, format, layout, row_group_rows):
    stat = source.stat()
    return {
        "path": str(source.resolve()), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns,
        "kind": kind, "order": order, "max_rows": None if order is not None else max_rows,
        "chunk_rows": chunk_rows, "columns": columns, "format": format,
        "layout": layout, "row_group_rows": row_group_rows,
    }  # fmt: skip


def ingest(
    source,
    out,
    *,
    order=None,
    max_rows=DEFAULT_MAX_ROWS,
    chunk_rows=DEFAULT_CHUNK_ROWS,
    columns=None,
    format=None,
    progress=True,
    resume=True,
    force=False,
    layout=None,
    row_group_rows=ROW_GROUP_ROWS,
) -> StoreInfo:
    """Ingest a galaxy catalog into a HEALPix-partitioned store (once; resumable).

    Parameters
    ----------
    source : path-like
        ``GLADE+.txt`` (optionally gzipped), read streaming; or any table
        :func:`piso.catalogs.read_catalog` reads (read whole, then chunked).
    out : path-like
        The store directory (created; a new or empty folder, or an unfinished store).
    order : int, optional
        Partition every non-empty NESTED pixel at this HEALPix order (0-10).
        Default: adaptive, HATS-like partitions of at most ``max_rows`` galaxies.
    max_rows : int
        Largest adaptive partition (galaxies).
    chunk_rows : int
        About this many input lines are parsed at a time (memory scales with it).
    columns, format
        Column mapping and format for a table source, as for ``read_catalog``.
    progress : bool
        Show progress bars (tqdm) on stderr.
    resume : bool
        Continue an unfinished ingest into ``out`` (default); False starts over.
    force : bool
        Replace a complete store, or an unfinished one of another source/options.
    layout : int, optional
        Store layout version (default :data:`~piso.catalogs._layout.FORMAT_VERSION`);
        1 writes the old layout (rows sorted by ``_healpix_29`` only), for comparisons.
    row_group_rows : int
        Parquet row-group size (galaxies): the distance slab a query reads or skips.

    Returns
    -------
    StoreInfo

    Raises
    ------
    PisoError
        A missing source, a folder that is not a store, a complete store without
        ``force``, or an unfinished ingest of another source or options.

    Notes
    -----
    Rows are validated as by :func:`piso.catalogs.read_glade_plus`, but instead of
    failing, bad lines (wrong field count, a non-number in a numeric column) and
    rows with a bad position or distance are skipped and counted; quasars and
    rows without distance are dropped and counted. Besides the columns
    ``read_glade_plus`` gives, the store keeps ``distance_err`` (d_L error, Mpc)
    and ``mag_w1`` (WISE W1).
    """
    from .table import detect_format

    from ..fileio import lock

    source = Path(source).expanduser()
    out = Path(out).expanduser()
    if source.is_dir():
        raise PisoError(f"{source}: is a folder, not a catalog file")
    if not source.is_file():
        raise PisoError(f"{source}: no such catalog file")
    if order is not None and not 0 <= int(order) <= MAX_ORDER:
        raise PisoError(f"--order must be between 0 and {MAX_ORDER}, not {order}")
    if int(max_rows) < 1:
        raise PisoError(f"--max-rows must be at least 1, got {max_rows}")
    if int(chunk_rows) < 1:
        raise PisoError(f"--chunk-rows must be at least 1, got {chunk_rows}")
    layout = L.FORMAT_VERSION if layout is None else int(layout)
    if layout not in (1, 2):
        raise PisoError(f"store layout must be 1 or 2, not {layout}")
    if int(row_group_rows) < 1:
        raise PisoError(f"row_group_rows must be at least 1, got {row_group_rows}")
    if out.exists() and not out.is_dir():
        raise PisoError(f"--out {out}: exists and is not a folder")
    if out.exists() and not _ours(out):
        raise PisoError(f"{out} exists and is not a piso catalog store; give a new or empty folder")
    order = None if order is None else int(order)
    kind = "glade+" if detect_format(source, format) == "glade+" else "table"
    identity = _identity(source, kind, order, int(max_rows), int(chunk_rows), columns, format, layout,
                         int(row_group_rows))
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    with lock(out / LOCK, "catalog ingest"):
        try:
            return _ingest_locked(source, out, order, max_rows, chunk_rows, columns, format, progress,
                                  resume, force, kind, identity)
        except BaseException:
            # a run that stored no chunk leaves nothing (so the corrected command is not blocked)
            if created and not (out / L.COMPLETE).exists():
                journal = _load(out / L.WORK) if (out / L.WORK / L.JOURNAL).is_file() else None
                if journal is None or not journal.get("chunks"):
                    shutil.rmtree(out, ignore_errors=True)
            elif (out / L.WORK / L.JOURNAL).is_file() and not _load(out / L.WORK).get("chunks"):
                shutil.rmtree(out / L.WORK, ignore_errors=True)
            raise


LOCK = ".lock"
"""Lock file of a store being written (``flock``: never stale)."""


def _ours(out):
    """Whether folder ``out`` is empty (but for a lock) or a piso store, finished or not."""
    names = {p.name for p in out.iterdir()} - {LOCK}
    return not names or (out / L.WORK).is_dir() or (out / L.COMPLETE).exists() or (out / L.MANIFEST).exists()


def _clean_leftovers(out):
    """Temporary files of a killed run (the caller holds the store's lock: none is live)."""
    for path in out.rglob("*"):
        name = path.name
        if path.is_file() and (name.endswith((".tmp", ".piso-tmp")) or ".tmp." in name):
            path.unlink(missing_ok=True)


def _ingest_locked(source, out, order, max_rows, chunk_rows, columns, format, progress, resume, force,
                   kind, identity):
    _clean_leftovers(out)
    work = out / L.WORK
    if (out / L.COMPLETE).exists() and work.exists():
        shutil.rmtree(work, ignore_errors=True)  # a run killed while removing its finished work
    journal = _load(work)
    if journal is not None and (journal.get("corrupt") or not journal.get("chunks")):
        shutil.rmtree(work, ignore_errors=True)  # corrupt, or from a run that failed before its first chunk
        journal = None
    if (out / L.COMPLETE).exists():
        if not force:
            raise PisoError(f"{out} is a complete catalog store; use --force to replace it")
        _clear(out)
        journal = None
    elif journal is None and not _ours(out):
        raise PisoError(f"{out} exists and is not a piso catalog store; give a new or empty folder")
    if journal is not None and isinstance(journal.get("identity"), dict) and "layout" not in journal["identity"]:
        # an ingest started by a piso before layout 2: its shards do not depend on the layout, and
        # queries prune by each row group's statistics whatever the row order, so it resumes as asked
        journal["identity"].update(layout=identity["layout"], row_group_rows=identity["row_group_rows"])
    if journal is not None and journal.get("identity") != identity:
        if resume and not force:
            raise PisoError(
                f"{out} holds an unfinished ingest of {journal.get('identity', {}).get('path')} with other "
                "options; rerun that ingest to resume it, or use --force to start over"
            )
        _clear(out)
        journal = None
    elif journal is not None and not resume:
        _clear(out)
        journal = None

    (work / "shards").mkdir(parents=True, exist_ok=True)
    if journal is None:
        journal = {
            "format": L.FORMAT_NAME, "identity": identity, "started": _now(), "elapsed": 0.0,
            "name": "GLADE+" if kind == "glade+" else source.name.split(".")[0],
            "extra": list(GLADE_EXTRA) if kind == "glade+" else [],
            "hist_order": max(L.SKYMAP_ORDER, order or 0),
            "chunks": [], "next": {"offset": 0, "line": 0}, "scan_done": False,
            "partitions": None, "reduced": 0,
        }  # fmt: skip
    run = _Run(source, out, journal, progress)
    run.save()
    resumed = len(journal["chunks"])
    if resumed:
        log.info("%s: resuming an unfinished ingest after %d chunk(s)", out, resumed)
    if not journal["scan_done"]:
        if kind == "glade+":
            _scan_glade(run, int(chunk_rows))
        else:
            _scan_table(run, int(chunk_rows), columns, format)
        journal["scan_done"] = True
        run.save()
    total = _total_counts(run)
    if not total.any():
        raise PisoError(f"{source}: no galaxies to store (every row was dropped; see the messages above)")
    if journal["partitions"] is None:
        journal["partitions"] = _partitions(total, journal["hist_order"], order, int(max_rows))
        run.save()
    _reduce(run)
    manifest = _finish(run, total)
    counts = dict(manifest["counts"])
    info = StoreInfo(
        path=out, rows=manifest["rows"], partitions=len(manifest["partitions"]),
        lines=counts.pop("lines", 0), dropped=counts, bad_lines=manifest["bad_lines"],
        notes=manifest["notes"], chunks=manifest["chunks"], resumed_chunks=resumed,
        seconds=time.perf_counter() - run.started,
        size_bytes=sum(f.stat().st_size for f in out.rglob("*") if f.is_file()),
    )  # fmt: skip
    for line in info.bad_lines:
        log.warning("%s: skipped %s", source, line)
    return info
