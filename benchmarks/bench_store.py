#!/usr/bin/env python
"""Ingest and query speed of the GLADE+ catalog store (issue 4).

Writes a synthetic file in the exact GLADE+ text format (40 columns, ``null``s as in
the real sample lines, 3 % quasars, uniform sky, p(d) ~ d^2 to 1 Gpc, 1 % without
distance) to a temp folder, ingests it in a subprocess (so that ru_maxrss is the
ingest's own peak), and times queries of the 90 % and 99 % credible areas of the
shared real sky maps (the map is read first; only the query is timed).

    python benchmarks/bench_store.py                  # 2 M rows, figures extrapolated to 22.5 M
    python benchmarks/bench_store.py --rows 22500000  # full size (about 6 GB of text)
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
}
FULL_ROWS = 22_500_000


def _ingest_child(source, out, chunk_rows):
    """Run in a subprocess: ingest, print one JSON line with time and peak memory."""
    from piso.catalogs.store import ingest

    t0 = time.perf_counter()
    info = ingest(source, out, chunk_rows=chunk_rows, progress=False)
    seconds = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    print(json.dumps({"seconds": seconds, "peak_bytes": peak, "rows": info.rows, "lines": info.lines,
                      "partitions": info.partitions, "size_bytes": info.size_bytes,
                      "dropped": info.dropped}))


def _size(path):
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rows", type=int, default=2_000_000, help="synthetic GLADE+ lines")
    parser.add_argument("--chunk-rows", type=int, default=500_000)
    parser.add_argument("--dir", help="work folder (default: a temp folder, removed)")
    parser.add_argument("--repeat", type=int, default=5, help="query repetitions (best and median reported)")
    parser.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return _ingest_child(args.child[0], args.child[1], int(args.child[2]))

    import numpy as np

    from piso.catalogs.store import open_store
    from piso.catalogs.synthetic_glade import write_synthetic_glade_plus
    from piso.localization import Localization

    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        source, out = Path(tmp) / "GLADE+.txt", Path(tmp) / "store"
        t0 = time.perf_counter()
        write_synthetic_glade_plus(source, args.rows, seed=1)
        print(f"wrote {args.rows} synthetic GLADE+ lines ({source.stat().st_size / 1e9:.2f} GB) "
              f"in {time.perf_counter() - t0:.1f} s", flush=True)
        proc = subprocess.run([sys.executable, __file__, "--child", str(source), str(out), str(args.chunk_rows)],
                              capture_output=True, text=True, check=False)
        if proc.returncode:
            sys.exit(proc.stderr)
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        scale = FULL_ROWS / args.rows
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
        print(f"{'input text (MB)':<28}{source.stat().st_size / 1e6:>14.1f}{source.stat().st_size * scale / 1e6:>18.0f}")
        print(f"{'partitions':<28}{r['partitions']:>14d}")
        print(f"dropped: {r['dropped']}{extrap}")

        store = open_store(out)
        print()
        print(f"{'map':<11}{'level':>6}{'area deg2':>11}{'files':>7}{'galaxies':>10}"
              f"{'at 22.5M':>10}{'best s':>9}{'median s':>10}")
        for label, path in MAPS.items():
            if not path.is_file():
                print(f"{label:<11} (missing: {path})")
                continue
            loc = Localization.read(path)
            for level in (0.9, 0.99):
                area = float(loc.area(level).value)
                times = []
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    galaxies = store.query(loc, level=level)
                    times.append(time.perf_counter() - t0)
                files = len(store.partitions_for(loc, level=level))
                print(f"{label:<11}{level:>6}{area:>11.0f}{files:>7d}{len(galaxies):>10d}"
                      f"{int(len(galaxies) * scale):>10d}{min(times):>9.3f}{float(np.median(times)):>10.3f}")
        print()
        print("query time grows with the galaxies returned; at 22.5 M rows multiply the rows read by "
              f"{scale:.1f} (target: <= 1 s for a <= 1000 deg2 region)" if scale > 1 else "")


if __name__ == "__main__":
    main()
