"""Run gwemopt 0.4.2 in galaxy-targeting mode (benchmark only; runs in the peers venv).

    /work/peers-venv/bin/python gwemopt_driver.py SKYMAP GALAXIES.ecsv OUT.json \
        --fov-deg 0.34 --exposure-s 240 --budget-s 27000

GALAXIES.ecsv: columns ra dec distmpc magb magk z PGC (what gwemopt's GLADE reader wants).
It makes a temporary HOME with ``Data/gwemopt/catalogs/glade.hdf5`` (astropy HDF5, path
``df``), writes a ``VLA.config`` into gwemopt's package config folder (square FOV,
``sat_sun_restriction`` set so that daytime counts, no readout/overhead: the budget is
time on source like PISO's), turns astropy's IERS auto-download off, runs
``gwemopt.run.run`` with ``--tilesType galaxy --doSchedule --ignore_observability`` and
writes the scheduled pointings (in schedule order), the wall time and the peak RSS.
"""

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("skymap")
    ap.add_argument("galaxies")
    ap.add_argument("out")
    ap.add_argument("--fov-deg", type=float, required=True)
    ap.add_argument("--exposure-s", type=float, required=True)
    ap.add_argument("--budget-s", type=float, required=True)
    ap.add_argument("--slew-rate", type=float, default=0.67)
    ap.add_argument("--galaxy-limit", type=int, default=100000)
    args = ap.parse_args()

    home = tempfile.mkdtemp(prefix="gwemopt-home-")
    os.environ["HOME"] = home
    from astropy.utils import iers

    iers.conf.auto_download = False
    iers.conf.auto_max_age = None
    from astropy.io.misc.hdf5 import write_table_hdf5
    from astropy.table import Table

    cat_dir = Path(home) / "Data" / "gwemopt" / "catalogs"
    cat_dir.mkdir(parents=True, exist_ok=True)
    gal = Table.read(args.galaxies, format="ascii.ecsv")
    gal["PGC"] = gal["PGC"].astype(str)
    write_table_hdf5(gal, str(cat_dir / "glade.hdf5"), path="df", overwrite=True)

    import gwemopt
    from gwemopt.paths import CONFIG_DIR

    cfg = CONFIG_DIR / "VLA.config"
    cfg.write_text(
        "filt r\nmagnitude 20.0\n"
        f"exposuretime {args.exposure_s}\n"
        "latitude 34.0784\nlongitude -107.6184\nelevation 2124.0\n"
        f"FOV_coverage {args.fov_deg}\nFOV {args.fov_deg}\n"
        "FOV_coverage_type square\nFOV_type square\n"
        f"slew_rate {args.slew_rate}\nreadout 0\nhorizon 8\n"
        "overhead_per_exposure 0.0\nfilt_change_time 0\n"
        "sat_sun_restriction 1.0\n"
        f"max_exposure {args.exposure_s}\n")
    out_dir = Path(home) / "out"
    days = args.budget_s / 86400.0
    argv = ["-t", "VLA", "-o", str(out_dir), "-e", str(Path(args.skymap).resolve()),
            "--doTiles", "--tilesType", "galaxy", "--doSchedule", "--catalog", "GLADE",
            "--galaxy_grade", "S", "--galaxy_limit", str(args.galaxy_limit),
            "--filters", "r", "--exposuretimes", str(args.exposure_s), "--doSingleExposure",
            "--Tobs", f"0.0,{days:.8f}", "--ignore_observability",
            "--timeallocationType", "powerlaw", "--scheduleType", "greedy"]
    t0 = time.perf_counter()
    from gwemopt.run import run

    status = "ok"
    try:
        run(argv)
    except Exception as exc:  # record what failed
        status = f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    pts = []
    sched = out_dir / "schedule_VLA.dat"
    if sched.exists():
        from gwemopt.io.schedule import read_schedule

        df = read_schedule(sched)
        for _, r in df.iterrows():
            pts.append({"ra": float(r["ra"]), "dec": float(r["dec"]), "exposure_s": float(r["texp"]),
                        "tobs": float(r["tobs"])})
    elif status == "ok":
        status = "no schedule file written"
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    Path(args.out).write_text(json.dumps({"status": status, "wall_s": wall, "peak_rss_mb": peak,
                                          "pointings": pts, "version": gwemopt.__version__,
                                          "argv": argv}))


if __name__ == "__main__":
    sys.exit(main())
