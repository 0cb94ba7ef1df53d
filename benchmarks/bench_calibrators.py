#!/usr/bin/env python
"""Share of a VLA S-band block spent on targets, calibrators, slews and waits, with and
without calibrator-aware ordering, on shared real sky maps.

For each map: galaxies uniform in the 90 % volume (piso.catalogs.uniform_in_volume, masses
from the bundled 50MGC catalog), the PISO plan for a 7.5 h block (VLA S band, D
configuration, 15 min phase cycle, defaults otherwise), scheduled from the first time in
2026-12-14.. when half of the probability is up, three ways:

* ``none``: targets only (no calibrators; the old schedule),
* ``global``: the calibrator-blind NNLS order, calibrator visits inserted afterwards,
* ``clustered``: targets grouped around their phase calibrator (calibrator-aware).

    python benchmarks/bench_calibrators.py [--galaxies 10000] [--hours 7.5]
"""

import argparse
import os
import time
from pathlib import Path

import astropy.units as u
from astropy.time import Time

HERE = Path(__file__).resolve().parent
SHARED = Path(os.environ.get("PISO_SHARED_DATA", HERE.parent.parent / "shared" / "data"))
MAPS = ["GW170817_skymap.fits.gz", "S190425z_bayestar.fits.gz", "S230518hbayestar.multiorder.fits"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--galaxies", type=int, default=10_000)
    ap.add_argument("--hours", type=float, default=7.5)
    args = ap.parse_args()
    from piso.calibrators import CalibratorSettings
    from piso.catalogs import read_catalog, uniform_in_volume
    from piso.localization import Localization
    from piso.pipeline import PlanRequest, example_paths, prepare, run
    from piso.schedule import ScheduleSettings, observable_mask, schedule_plan
    from piso.visibility import next_time_up

    block = args.hours * 3600.0
    mass = read_catalog(example_paths()[1])
    print(f"{'map':34s} {'mode':9s} {'ptgs':>5s} {'sched':>5s} {'target':>7s} {'calib':>7s} {'slew':>7s} "
          f"{'wait':>6s} {'setup':>6s} {'free':>6s} {'cal scans':>9s} {'n cals':>6s} {'P sched':>8s} {'s':>5s}")
    for name in MAPS:
        path = SHARED / "skymaps" / name
        loc = Localization.read(path)
        cat = uniform_in_volume(loc, args.galaxies, seed=2, mass_from=mass)
        inputs = prepare(PlanRequest(str(path), cat, time_budget=block * u.s))
        pr = inputs.problem
        ra, dec = cat.ra_deg[pr.index], cat.dec_deg[pr.index]
        start = next_time_up(inputs.telescope, ra, dec, pr.prob, Time("2026-12-14T00:00:00"), min_fraction=0.5)
        ok = observable_mask(inputs.telescope, ra, dec, start, start + block * u.s, min_duration=60.0)
        from piso.planner import Problem

        sub = Problem(index=pr.index[ok], vec=pr.vec[ok], prob=pr.prob[ok], distance_mpc=pr.distance_mpc[ok])
        plan = run(inputs, "piso", problem=sub, budget_s=block)
        for mode in ("none", "global", "clustered"):
            cs = None if mode == "none" else CalibratorSettings(config="D", cycle_s=900.0, ordering=mode)
            t = time.perf_counter()
            out = schedule_plan(plan, "vla", ScheduleSettings(start=start, calibrators=cs), budget_s=block)
            dt = time.perf_counter() - t
            s = out.summary
            tgt, cal = s["total_exposure_s"], s.get("total_calibrator_s", 0.0)
            slew, wait, setup = s["total_slew_s"], s["idle_s"], s.get("setup_s", 0.0)
            free = block - tgt - cal - slew - wait - setup
            ncal = len({c["name"] for c in s.get("calibrators", {}).get("chosen", []) if c["kind"] == "phase"})
            pct = lambda x: f"{100 * x / block:6.1f}%"  # noqa: E731
            print(f"{name:34s} {mode:9s} {len(plan.pointings):5d} {s['n_scheduled']:5d} {pct(tgt)} {pct(cal)} "
                  f"{pct(slew)} {pct(wait)[1:]} {pct(setup)[1:]} {pct(free)[1:]} {s.get('n_calibrator_scans', 0):9d} "
                  f"{ncal:6d} {s['scheduled_probability']:8.4f} {dt:5.1f}")


if __name__ == "__main__":
    main()
