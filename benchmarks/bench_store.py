#!/usr/bin/env python
"""Ingest and query speed of the GLADE+ catalog store (issues 4 and 12).

Writes a synthetic file in the exact GLADE+ text format (40 columns, ``null``s as in
the real sample lines, 3 % quasars, uniform sky, p(d) ~ d^2 to 1 Gpc, 1 % without
distance) to a temp folder, ingests it in a subprocess (so that ru_maxrss is the
ingest's own peak), and times queries of the shared real sky maps (the map is read
first; only the query is timed; wall and CPU time, best and median of --repeat):

* ``area``: the 90 % / 99 % credible area, every distance (as in issue 4);
* ``area+d``: the area within the distance range a plan reads (``piso plan``: the
  99 % area and the 99.9 % volume's overall distance range, here at the same level);
* ``volume``: the credible volume (``volume=True``: per-cell distance intervals),
  all columns, and ``vol,plan`` with only the columns a mass-weighted plan needs.
  ``first s`` is the first call, which also computes the volume's threshold.

    python benchmarks/bench_store.py                  # 2 M rows, figures extrapolated to 22.5 M
    python benchmarks/bench_store.py --rows 22500000  # full size (about 6 GB of text)
    python benchmarks/bench_store.py --layout 1       # the layout before issue 12
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SHARED = Path(os.environ.get("PISO_SHARED_DATA", HERE.parent.parent / "shared" / "data"))
MAPS = {
    "GW170817": SHARED / "skymaps" / "GW170817_skymap.fits.gz",
    "S190425z": SHARED / "skymaps" / "S190425z_bayestar.fits.gz",
    "S200105ae": SHARED / "skymaps" / "S200105ae.fits.gz",
    "S230518h": SHARED / "skymaps" / "S230518hbayestar.multiorder.fits",
    "S240422ed": SHARED / "skymaps" / "S240422ed_bayestar.fits.gz",
    "MS181101ab": SHARED / "skymaps" / "MS181101ab_bayestar.multiorder.fits",
}
FULL_ROWS = 22_500_000


def _ingest_child(source, out, chunk_rows, layout, row_group_rows):
    """Run in a subprocess: ingest, print one JSON line with time and peak memory."""
    from piso.catalogs.store import ingest

    import inspect

    options = {"layout": layout, "row_group_rows": row_group_rows}
    if "layout" not in inspect.signature(ingest).parameters:  # piso before issue 12: one layout
        options = {}
    t0 = time.perf_counter()
    info = ingest(source, out, chunk_rows=chunk_rows, progress=False, **options)
    seconds = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    print(json.dumps({"seconds": seconds, "peak_bytes": peak, "rows": info.rows, "lines": info.lines,
                      "partitions": info.partitions, "size_bytes": info.size_bytes,
                      "dropped": info.dropped}))


def _size(path):
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def _timed(fn, repeat):
    """(result, first wall s, best wall s, median wall s, median CPU s) of ``repeat`` calls."""
    import numpy as np

    walls, cpus = [], []
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return out, walls[0], min(walls), float(np.median(walls)), float(np.median(cpus))


def _queries(store, loc, level):
    """The benchmark's queries of one map at one level: label -> callable."""
    import inspect

    queries = {"area": lambda: store.query(loc, level=level)}
    if loc.is_3d:
        _, r_lo, r_hi = loc.credible_intervals(level)
        drange = (float(r_lo.min()), float(r_hi.max()))
        queries["area+d"] = lambda: store.query(loc, level=level, distance_range=drange)
        if "volume" in inspect.signature(store.query).parameters:
            queries["volume"] = lambda: store.query(loc, level=level, volume=True)
            queries["vol,plan"] = lambda: store.query(loc, level=level, volume=True, columns=("mass",))
        else:  # piso before issue 12: the area and distance range, then the exact cut in numpy
            def volume():
                g = store.query(loc, level=level, distance_range=drange)
                return g.select(loc.in_credible_volume(g.ra_deg, g.dec_deg, g.distance_mpc, level))

            queries["volume"] = volume
    return queries


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rows", type=int, default=2_000_000, help="synthetic GLADE+ lines")
    parser.add_argument("--chunk-rows", type=int, default=500_000)
    parser.add_argument("--layout", type=int, default=None, help="store layout (default: the current one)")
    parser.add_argument("--row-group-rows", type=int, default=None, help="Parquet row-group size")
    parser.add_argument("--dir", help="work folder (default: a temp folder); with --keep, kept")
    parser.add_argument("--keep", action="store_true", help="keep the synthetic file and store in --dir")
    parser.add_argument("--store", help="query this existing store (skip writing and ingesting)")
    parser.add_argument("--maps", nargs="*", help=f"maps to query (default: {' '.join(MAPS)})")
    parser.add_argument("--levels", type=float, nargs="*", default=[0.9, 0.99])
    parser.add_argument("--kinds", nargs="*", help="queries to time (area, area+d, volume, vol,plan; default all)")
    parser.add_argument("--repeat", type=int, default=5, help="query repetitions (best and median reported)")
    parser.add_argument("--child", nargs=5, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        c = args.child
        return _ingest_child(c[0], c[1], int(c[2]), None if c[3] == "-" else int(c[3]), int(c[4]))

    from contextlib import nullcontext

    from piso.catalogs import ingest as ingest_module
    from piso.catalogs.store import open_store
    from piso.catalogs.synthetic_glade import write_synthetic_glade_plus
    from piso.localization import Localization

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the start", flush=True)
    keep = args.keep and args.dir
    with nullcontext(args.dir) if keep else tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        scale = 1.0
        if args.store:
            out = Path(args.store)
            scale = FULL_ROWS / open_store(out).manifest["counts"]["lines"]
        else:
            Path(tmp).mkdir(parents=True, exist_ok=True)
            row_group_rows = args.row_group_rows or getattr(ingest_module, "ROW_GROUP_ROWS", 16_384)
            layout = "-" if args.layout is None else str(args.layout)
            source = Path(tmp) / f"GLADE+{args.rows}.txt"
            out = Path(tmp) / f"store{args.rows}-layout{layout}-rg{row_group_rows}"
            t0 = time.perf_counter()
            if not source.is_file():
                write_synthetic_glade_plus(source, args.rows, seed=1)
            print(f"wrote {args.rows} synthetic GLADE+ lines ({source.stat().st_size / 1e9:.2f} GB) "
                  f"in {time.perf_counter() - t0:.1f} s", flush=True)
            scale = FULL_ROWS / args.rows
        if not args.store and (out / "_COMPLETE").is_file():
            print(f"{out}: kept from an earlier run (--keep), not ingested again")
        elif not args.store:
            proc = subprocess.run([sys.executable, __file__, "--child", str(source), str(out),
                                   str(args.chunk_rows), layout, str(row_group_rows)],
                                  capture_output=True, text=True, check=False)
            if proc.returncode:
                sys.exit(proc.stderr)
            r = json.loads(proc.stdout.strip().splitlines()[-1])
            print()
            print(f"{'ingest':<28}{'measured':>14}{'at 22.5 M rows':>18}{'target':>10}")
            extrap = "" if args.rows >= FULL_ROWS else " (extrapolated, linear)"
            rate = r["lines"] / r["seconds"]
            print(f"{'rows read':<28}{r['lines']:>14,d}{FULL_ROWS:>18,d}")
            print(f"{'galaxies stored':<28}{r['rows']:>14,d}{int(r['rows'] * scale):>18,d}")
            print(f"{'time (s)':<28}{r['seconds']:>14.1f}{r['seconds'] * scale:>18.0f}{'1200':>10}")
            print(f"{'rows/s':<28}{rate:>14,.0f}{rate:>18,.0f}")
            print(f"{'peak memory (MB)':<28}{r['peak_bytes'] / 1e6:>14.0f}{'(bounded: chunk + partition)':>18}  2000")
            print(f"{'store size (MB)':<28}{r['size_bytes'] / 1e6:>14.1f}{r['size_bytes'] * scale / 1e6:>18.0f}")
            print(f"{'input text (MB)':<28}{source.stat().st_size / 1e6:>14.1f}"
                  f"{source.stat().st_size * scale / 1e6:>18.0f}")
            print(f"{'partitions':<28}{r['partitions']:>14d}")
            print(f"dropped: {r['dropped']}{extrap}")

        store = open_store(out)
        m = store.manifest
        print(f"\nstore {out}: layout {m['format_version']}, {m['rows']} galaxies, {len(m['partitions'])} "
              f"partitions, row groups of {m.get('row_group_rows', 16_384)}, load {os.getloadavg()[0]:.1f}")
        print(f"{'map':<11}{'level':>6}{'area deg2':>10}{'query':>9}{'files':>6}{'rows read':>10}"
              f"{'galaxies':>9}{'at 22.5M':>9}{'first s':>8}{'best s':>8}{'median s':>9}{'CPU s':>7}")
        for label in args.maps or list(MAPS):
            path = MAPS.get(label, Path(label))
            if not path.is_file():
                print(f"{label:<11} (missing: {path})")
                continue
            for level in args.levels:
                loc = Localization.read(path)  # a fresh map: the first call computes its thresholds
                area = float(loc.area(level).value)
                for kind, fn in _queries(store, loc, level).items():
                    if args.kinds and kind not in args.kinds:
                        continue
                    galaxies, first, best, median, cpu = _timed(fn, args.repeat)
                    stats = getattr(store, "last_query", None) or {}
                    files = stats.get("files", len(store.partitions_for(loc, level=level)))
                    rows = stats.get("rows_read")
                    print(f"{label:<11}{level:>6}{area:>10.0f}{kind:>9}{files:>6d}"
                          f"{'' if rows is None else rows:>10}{len(galaxies):>9d}{int(len(galaxies) * scale):>9d}"
                          f"{first:>8.3f}{best:>8.3f}{median:>9.3f}{cpu:>7.3f}", flush=True)
        print(f"\nload average {os.getloadavg()[0]:.1f} at the end")
        if scale > 1:
            print(f"query time grows with the rows read; at 22.5 M rows multiply the rows read by {scale:.1f} "
                  "(or run with --rows 22500000)")


if __name__ == "__main__":
    main()
