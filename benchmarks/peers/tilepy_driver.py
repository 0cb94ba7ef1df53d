"""Run tilepy 3.0.8 in 3D (galaxy) mode (benchmark only; runs in the tilepy venv).

    /work/peers-venv-tilepy/bin/python tilepy_driver.py SKYMAP GALAXIES.ecsv OUT.json \
        --fov-deg 0.19 --exposure-s 240 --budget-s 27000 --start 2026-12-14T03:00:00

GALAXIES.ecsv: columns ra dec distmpc magb. It writes the PyTables catalog tilepy reads
(``/catalog`` with no_GLADE RA Dec d_L B_mag), puts ``de440s.bsp`` in the working folder
(a copy of skyfield-data's ``de421.bsp``: skyfield reads the kernel, not the name), sets a
VLA-like observatory (circle of radius ``--fov-deg``, zenith <= 82 deg, Sun and Moon
allowed up: radio observes by day), one run per ``--exposure-s`` up to the budget, one
night, strategy ``integrated``, and calls ``GetSchedule``; it writes the suggested
pointings (in order), the wall time and the peak RSS.
"""

import argparse
import datetime
import json
import os
import resource
import shutil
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
    ap.add_argument("--start", default="2026-12-14T03:00:00")
    ap.add_argument("--hrnside", type=int, default=1024)
    ap.add_argument("--reduced-nside", type=int, default=256)
    ap.add_argument("--strategy", default="integrated")
    args = ap.parse_args()

    work = Path(tempfile.mkdtemp(prefix="tilepy-"))
    os.chdir(work)
    from astropy.utils import iers

    iers.conf.auto_download = False
    iers.conf.auto_max_age = None
    import numpy as np
    import skyfield_data
    import tables
    from astropy.table import Table

    shutil.copy(Path(skyfield_data.get_skyfield_data_path()) / "de421.bsp", work / "de440s.bsp")
    gal = Table.read(args.galaxies, format="ascii.ecsv")
    rec = np.zeros(len(gal), dtype=[("no_GLADE", "i8"), ("RA", "f8"), ("Dec", "f8"), ("d_L", "f8"),
                                     ("B_mag", "f8")])
    rec["no_GLADE"] = np.arange(len(gal))
    rec["RA"], rec["Dec"], rec["d_L"], rec["B_mag"] = gal["ra"], gal["dec"], gal["distmpc"], gal["magb"]
    with tables.open_file(str(work / "galaxies.h5"), mode="w") as h5:
        h5.create_table("/", "catalog", rec)

    import tilepy
    from tilepy.include.CampaignDefinition import ObservationParameters
    from tilepy.include.ObservationScheduler import GetSchedule

    runs = int(args.budget_s // args.exposure_s)
    obspar = ObservationParameters()
    obspar.from_args(
        obsName="VLA", eventName="event", lat=34.0784, lon=-107.6184, height=2124.0,
        sunDown=90, moonDown=90, EarthDown=0, moonGrey=90, moonPhase=100,
        minMoonSourceSeparation=0, maxMoonSourceSeparation=180, maxZenith=82.0,
        FOV=args.fov_deg, maxRuns=runs, maxNights=1, duration=args.exposure_s / 60.0,
        minDuration=args.exposure_s / 60.0, useGreytime=False, minSlewing=0.0,
        minimumProbCutForCatalogue=0.0, minProbcut=0.0, distCut=1e5, doPlot=False,
        secondRound=False, zenithWeighting=1.0, percentageMOC=0.9,
        reducedNside=args.reduced_nside, HRnside=args.hrnside, mangrove=False)
    obspar.algorithm = "3D"
    obspar.strategy = args.strategy
    obspar.doRank = False
    obspar.locCut = None
    obspar.add_parsed_args(str(Path(args.skymap).resolve()),
                           datetime.datetime.fromisoformat(args.start), str(work), "galaxies.h5",
                           str(work / "out"), None)
    t0 = time.perf_counter()
    status = "ok"
    try:
        GetSchedule(obspar)
    except Exception as exc:  # record what failed
        import traceback

        traceback.print_exc()
        status = f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    pts = []
    found = list((work / "out").rglob("SuggestedPointings_GalProbOptimisation.txt"))
    if found:
        from astropy.io import ascii

        t = ascii.read(found[0])
        rac = [c for c in t.colnames if c.lower().startswith("ra")][0]
        decc = [c for c in t.colnames if c.lower().startswith("dec")][0]
        for r in t:
            pts.append({"ra": float(r[rac]), "dec": float(r[decc]), "exposure_s": args.exposure_s})
    elif status == "ok":
        status = "no pointings file written"
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    Path(args.out).write_text(json.dumps({"status": status, "wall_s": wall, "peak_rss_mb": peak,
                                          "pointings": pts, "version": tilepy.__version__}))


if __name__ == "__main__":
    sys.exit(main())
