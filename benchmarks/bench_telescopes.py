#!/usr/bin/env python
"""One physical limit, four telescopes: t_ref, pointings, probability and the block's time on
targets / calibrators / slews per telescope and band, on shared real sky maps.

For each map: galaxies uniform in the 90 % volume (piso.catalogs.uniform_in_volume, masses
from the bundled 50MGC catalog), the PISO plan of a 7.5 h block with every default (the
paper's luminosity limit through each band's own sensitivity, calibrators on at the
observatory's cadence), started at the first time from 2026-12-14T00:00 UTC when half of the
region's probability is up for that telescope. The VLA runs in D configuration (--config D).

Columns: t_ref (s at 200 Mpc on axis), pointings scheduled, probability covered (galaxy-
weighted), hours on targets, on calibrator scans, slewing (all slews), and calibration
(calibrator scans + slews into and out of them) as a share of the block, with the number of
phase calibrators and the median target-calibrator separation.

    python benchmarks/bench_telescopes.py [--galaxies 20000] [--hours 7.5] [--maps GW170817 ...]
"""

import argparse
import os
import time
import warnings
from pathlib import Path

import astropy.units as u
from astropy.time import Time

HERE = Path(__file__).resolve().parent
SHARED = Path(os.environ.get("PISO_SHARED_DATA", HERE.parent.parent / "shared" / "data"))
MAPS = {"S190425z": "S190425z_bayestar.fits.gz", "S230518h": "S230518hbayestar.multiorder.fits",
        "S200105ae": "S200105ae.fits.gz", "GW170817": "GW170817_skymap.fits.gz"}
SETUPS = [("vla", "S"), ("vla", "L"), ("meerkat", "L"), ("meerkat", "UHF"), ("atca", "16cm"), ("ugmrt", "B4")]


def one(path, cat, telescope, band, hours):
    from piso.calibrators import CalibratorSettings
    from piso.calibrators.select import calibration_summary
    from piso.export import schedule_table
    from piso.pipeline import PlanRequest, observe, prepare
    from piso.schedule import ScheduleSettings
    from piso.visibility import next_time_up

    inputs = prepare(PlanRequest(str(path), cat, telescope=telescope, band=band, time_budget=hours * u.h))
    pr = inputs.problem
    ra, dec = inputs.catalog.ra_deg[pr.index], inputs.catalog.dec_deg[pr.index]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            start = next_time_up(inputs.telescope, ra, dec, pr.prob, Time("2026-12-14T00:00:00"), min_fraction=0.5)
        except Exception:
            return inputs, None, None
    config = "D" if telescope == "vla" else None
    cs = CalibratorSettings(band=band, config=config)
    plan = observe(inputs, "piso", ScheduleSettings(start=start, calibrators=cs))
    table = schedule_table(plan)
    cal = calibration_summary(table, telescope, config, hours * 3600)
    return inputs, plan, cal


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--galaxies", type=int, default=20_000)
    ap.add_argument("--hours", type=float, default=7.5)
    ap.add_argument("--maps", nargs="*", default=list(MAPS))
    ap.add_argument("--setups", nargs="*", help="telescope:band pairs (default: all six)")
    args = ap.parse_args()
    from piso.catalogs import read_catalog, uniform_in_volume
    from piso.export._common import kinds as kinds_of
    from piso.localization import Localization
    from piso.pipeline import example_paths

    setups = [tuple(s.split(":")) for s in args.setups] if args.setups else SETUPS
    mass = read_catalog(example_paths()[1])
    block = args.hours * 3600.0
    print(f"{'event':9s} {'telescope':8s} {'band':4s} {'t_ref s':>8s} {'ptgs':>5s} {'prob':>7s} "
          f"{'target h':>8s} {'cal h':>6s} {'slew h':>6s} {'calib %':>7s} {'n pcal':>6s} {'sep med':>7s} "
          f"{'wall s':>6s}")
    for event in args.maps:
        path = SHARED / "skymaps" / MAPS.get(event, event)
        loc = Localization.read(path)
        cat = uniform_in_volume(loc, args.galaxies, seed=2, mass_from=mass)
        for telescope, band in setups:
            t0 = time.perf_counter()
            inputs, plan, cal = one(path, cat, telescope, band, args.hours)
            t_ref = inputs.exposure.reference_time.to_value(u.s)
            if plan is None:
                print(f"{event:9s} {telescope:8s} {band:4s} {t_ref:8.1f}   (region never half up)")
                continue
            s = plan.summary
            from piso.export import schedule_table

            table = schedule_table(plan)
            kinds = kinds_of(table)
            tgt = sum(float(e) for e, k in zip(table["exposure_s"], kinds) if k == "target")
            slews = float(s.get("total_slew_s", 0.0))
            sep = cal.get("separation_deg", {}).get("median", float("nan"))
            print(f"{event:9s} {telescope:8s} {band:4s} {t_ref:8.1f} {s['n_pointings']:5d} {s['probability']:7.4f} "
                  f"{tgt / 3600:8.2f} {cal['scans_s'] / 3600:6.2f} {slews / 3600:6.2f} "
                  f"{100 * cal['total_s'] / block:6.1f}% {cal['n_phase_calibrators']:6d} {sep:7.1f} "
                  f"{time.perf_counter() - t0:6.1f}", flush=True)


if __name__ == "__main__":
    main()
