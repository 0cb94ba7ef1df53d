#!/usr/bin/env python
"""Speed and outcome of `piso plan` on the shared real sky maps (issue: core planner).

For each map, with the bundled 50MGC catalog and with synthetic catalogs of 1e4 and
1e5 galaxies at constant density in the 90 % volume (masses drawn from 50MGC), it
prints the wall time (reading + weighting, and selection), the peak memory of the
process, and pointings / galaxies / probability for PISO and galaxy-ranked
(VLA S band, 7.5 h, 240 s at 200 Mpc, 10 % beam cut). Every case runs in its own
process so that peak memory is the case's own.

    python benchmarks/bench_plan.py               # all maps, all catalogs
    python benchmarks/bench_plan.py --quick       # 50MGC and 1e4 only
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SHARED = Path(os.environ.get("PISO_SHARED_DATA", HERE.parent.parent / "shared" / "data"))
MAPS = {
    "GW170817 (flat 1024)": SHARED / "skymaps" / "GW170817_skymap.fits.gz",
    "GW170817 (bundled MOC)": None,
    "S190425z": SHARED / "skymaps" / "S190425z_bayestar.fits.gz",
    "S200105ae": SHARED / "skymaps" / "S200105ae.fits.gz",
    "S230518h": SHARED / "skymaps" / "S230518hbayestar.multiorder.fits",
}


def one_case(skymap, catalog, n, seed=1):
    """Run both methods in this process; print one JSON line."""
    import numpy as np
    import astropy.units as u

    from piso.catalogs import read_catalog, uniform_in_volume
    from piso.localization import Localization
    from piso.pipeline import PlanRequest, example_paths, prepare, run

    ex_map, ex_cat = example_paths()
    skymap = skymap or str(ex_map)
    t0 = time.perf_counter()
    if n:
        loc = Localization.read(skymap)
        cat = uniform_in_volume(loc, n, seed=seed, mass_from=read_catalog(ex_cat))
    else:
        cat = str(ex_cat)
    t_cat = time.perf_counter() - t0
    out = {"catalog_s": t_cat}
    try:
        inputs = prepare(PlanRequest(skymap, cat))
    except Exception as exc:  # e.g. no catalog galaxy in the region
        out["error"] = " ".join(str(exc).split())
        print(json.dumps(out))
        return
    out["prepare_s"] = inputs.prepare_s
    out["n_region"] = len(inputs.problem)
    for method in ("piso", "ranked"):
        t = time.perf_counter()
        plan = run(inputs, method)
        out[method] = {"select_s": plan.summary["wall_time_s"]["select"],
                       "run_s": time.perf_counter() - t,
                       "pointings": plan.summary["n_pointings"], "galaxies": plan.summary["n_galaxies"],
                       "probability": plan.summary["probability"], "time_used_s": plan.summary["time_used_s"]}
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))
    del np, u


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--case", nargs=2, metavar=("SKYMAP", "N"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        one_case(None if args.case[0] == "-" else args.case[0], None, int(args.case[1]))
        return
    sizes = [0, 10_000] if args.quick else [0, 10_000, 100_000]
    print(f"{'map':24s} {'catalog':>8s} {'region':>7s} {'read+weight':>11s} {'PISO sel.':>9s} {'ranked':>7s} "
          f"{'peak MB':>8s} | {'PISO ptg/gal/prob':>22s} | {'ranked ptg/gal/prob':>22s}")
    for name, path in MAPS.items():
        if path is not None and not path.exists():
            print(f"{name:24s} missing {path}")
            continue
        for n in sizes:
            if n >= 100_000 and path is not None and "GW170817" in name:
                print(f"{name:24s} {n:8.0e} skipped: 1e5 galaxies in GW170817's 227 Mpc3 would be ~15000x "
                      "the real galaxy density (the 1e4 case is already 1500x)")
                continue
            if n >= 100_000 and path is None:
                continue
            t = time.perf_counter()
            proc = subprocess.run([sys.executable, __file__, "--case", str(path) if path else "-", str(n)],
                                  capture_output=True, text=True)
            wall = time.perf_counter() - t
            label = "50MGC" if n == 0 else f"{n:.0e}"
            try:
                r = json.loads(proc.stdout.strip().splitlines()[-1])
            except (IndexError, json.JSONDecodeError):
                print(f"{name:24s} {label:>8s} failed: {proc.stderr.strip().splitlines()[-1:]}")
                continue
            if "error" in r:
                print(f"{name:24s} {label:>8s} {'-':>7s} {r['error'][:100]}")
                continue
            p, k = r["piso"], r["ranked"]
            print(f"{name:24s} {label:>8s} {r['n_region']:7d} {r['prepare_s']:10.2f}s {p['select_s']:8.2f}s "
                  f"{k['select_s']:6.2f}s {r['peak_rss_mb']:8.0f} | {p['pointings']:5d} {p['galaxies']:6d} "
                  f"{p['probability']:9.4f} | {k['pointings']:5d} {k['galaxies']:6d} {k['probability']:9.4f}"
                  f"   (process {wall:.1f}s)")


if __name__ == "__main__":
    main()
