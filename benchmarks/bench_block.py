"""Observing blocks on the shared maps: pointings, probability, block use (issue 10).

    PYTHONPATH=src python benchmarks/bench_block.py [--maps A B ...] [--json out.json]

Each map gets a synthetic 20 000-galaxy catalog drawn uniformly in its 90 % volume
(seed 1), VLA S band, 7.5 h, a fixed start (2026-12-15T00:00 UTC), calibrators on and off.
Prints one row per case: pointings, scans, probability, time on targets / calibrators /
slews / waits, and the block end. Runs on any piso version with ``pipeline.observe``.
"""

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import astropy.units as u
from astropy.time import Time

warnings.simplefilter("ignore")
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "skymaps"
MAPS = ["S190425z_bayestar.fits.gz", "S230518hbayestar.multiorder.fits", "S200105ae.fits.gz",
        "GW170817_skymap.fits.gz", "MS181101ab_bayestar.multiorder.fits", "S240422ed_bayestar.fits.gz",
        "S200129m_bayestar.multiorder.fits", "S190814bv_5_LALInference.v1.fits.gz"]


def one(path, telescope, band, calibrators, start, hours=7.5, n=20000):
    from piso.calibrators.select import CalibratorSettings
    from piso.catalogs.synthetic import uniform_in_volume
    from piso.localization import Localization
    from piso.pipeline import PlanRequest, observe, prepare
    from piso.schedule import ScheduleSettings

    loc = Localization.read(path)
    cat = uniform_in_volume(loc, n, seed=1)
    inputs = prepare(PlanRequest(skymap=str(path), catalog=cat, telescope=telescope, band=band,
                                 time_budget=hours * u.h))
    settings = ScheduleSettings(start=Time(start), calibrators=CalibratorSettings(band=band) if calibrators else None)
    t0 = time.perf_counter()
    plan = observe(inputs, "piso", settings)
    wall = time.perf_counter() - t0
    s = plan.summary
    rows = getattr(plan, "scans", None) or plan.pointings  # scans (piso-plan/2) or rows per scan (v1)
    kinds = [getattr(p, "kind", None) or p.extra.get("kind") or "target" for p in rows]
    names = {p.name for p, k in zip(rows, kinds) if k == "target"}
    exp_t = sum(p.exposure_s for p, k in zip(rows, kinds) if k == "target")
    exp_c = sum(p.exposure_s for p, k in zip(rows, kinds) if k != "target")
    plan.pointings = rows
    return {"map": Path(path).name.split(".")[0], "tel": f"{telescope} {band}", "cal": calibrators,
            "pointings": len(names), "scans": len(plan.pointings), "P": round(s["probability"], 5),
            "targets_h": round(exp_t / 3600, 3), "cal_h": round(exp_c / 3600, 3),
            "slew_h": round(s.get("total_slew_s", 0) / 3600, 3), "wait_h": round(s.get("idle_s", 0) / 3600, 3),
            "end": str(s.get("end_utc", ""))[:19], "observe_s": round(wall, 1)}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--maps", nargs="*", default=MAPS)
    ap.add_argument("--telescope", default="vla")
    ap.add_argument("--band", default="S")
    ap.add_argument("--start", default="2026-12-15T00:00:00")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    rows = []
    for m in a.maps:
        for cal in (False, True):
            r = one(SHARED / m, a.telescope, a.band, cal, a.start)
            rows.append(r)
            print(" | ".join(str(v) for v in r.values()), flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    sys.exit(main())
