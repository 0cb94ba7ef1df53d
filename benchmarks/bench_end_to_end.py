#!/usr/bin/env python
"""Whole-process wall time and peak memory of ``piso plan`` (issue 12).

Every case runs ``piso plan MAP --catalog CAT ... -q -o plan.json`` in its own process
and measures the wall time and the peak RSS of that child (``resource.getrusage
(RUSAGE_CHILDREN)`` after it ends, which on Linux is the largest child so far, so the
children are run from a fresh grandchild each). Beside each map: the time ligo.skymap
takes to read it (``read_sky_map(path, moc=True)``), whole process (import + read)
and the read call alone, in the same run; beside gwemopt's galaxy mode when its venv
exists (``/work/peers-venv``, see ``benchmarks/peers/``; VLA S rows by default, whole process,
cached by inputs in ``--cache``), else a note.

Catalogs: synthetic GLADE+ text files (40 columns, ``null`` for missing), galaxies
drawn uniformly in each map's 90 % credible volume (``piso.catalogs.uniform_in_volume``,
masses from 50MGC), seeded, cached in ``--cache``; and the bundled 50MGC catalog.

    python benchmarks/bench_end_to_end.py                       # all cases, this checkout
    python benchmarks/bench_end_to_end.py --piso-path /work/main/src --label before
    python benchmarks/bench_end_to_end.py --cases S190425z-1e5 --repeat 3
    python benchmarks/bench_end_to_end.py --markdown benchmarks/results/end_to_end.md
    python benchmarks/bench_end_to_end.py --only-gwemopt           # fill the gwemopt cache first
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"
SHARED = Path(os.environ.get("PISO_SHARED_DATA", HERE.parent.parent / "shared" / "data"))
SKY = SHARED / "skymaps"
PEERS_PY = Path(os.environ.get("PISO_PEERS_PYTHON", "/work/peers-venv/bin/python"))
PISO = str(Path(sys.executable).parent / "piso") if (Path(sys.executable).parent / "piso").exists() \
    else (shutil.which("piso") or "piso")
TELESCOPES = {"VLA S": ["--telescope", "vla", "--band", "S"],
              "MeerKAT L": ["--telescope", "meerkat", "--band", "L"]}

#: name -> (sky map, catalog: number of synthetic galaxies or "50MGC")
CASES = {
    "S190425z-1e5": (SKY / "S190425z_bayestar.fits.gz", 100_000),
    "GW170817-dense-1e4": (SKY / "GW170817_skymap.fits.gz", 10_000),
    "GW170817-50MGC": (SKY / "GW170817_skymap.fits.gz", "50MGC"),
    "S200105ae-1e5": (SKY / "S200105ae.fits.gz", 100_000),
    "S230518h-1e5": (SKY / "S230518hbayestar.multiorder.fits", 100_000),
    "S240422ed-1e5": (SKY / "S240422ed_bayestar.fits.gz", 100_000),
    # 31 deg2 at 40 Mpc: 1e4 galaxies is already the density of the dense GW170817 case x 5
    "MS181101ab-1e4": (SKY / "MS181101ab_bayestar.multiorder.fits", 10_000),
}
DENSE = {"GW170817-dense-1e4", "MS181101ab-1e4"}


def write_glade_text(catalog, path):
    """A GalaxyCatalog as GLADE+ text (40 columns, ``null`` where piso reads nothing)."""
    import numpy as np

    n = len(catalog)
    cols = [np.full(n, "null", dtype=object) for _ in range(40)]
    cols[0] = np.arange(1, n + 1).astype(str)
    cols[7] = np.full(n, "G", dtype=object)
    cols[8] = np.char.mod("%.6f", catalog.ra_deg)
    cols[9] = np.char.mod("%.6f", catalog.dec_deg)
    cols[28] = np.char.mod("%.7f", catalog.distance_mpc * 67.7 / 299792.458)
    cols[32] = np.char.mod("%.6f", catalog.distance_mpc)
    cols[34] = np.full(n, "1", dtype=object)
    cols[35] = np.char.mod("%.5g", catalog.mass_msun / 1e10)
    cols[37] = np.full(n, "1", dtype=object)
    lines = [" ".join(row) for row in zip(*cols)]
    tmp = Path(str(path) + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)


def catalog_for(skymap, n, cache, seed=1):
    """Path of the catalog of a case (made once, cached)."""
    if n == "50MGC":
        sys.path.insert(0, str(SRC))
        from piso.pipeline import example_paths

        return str(example_paths()[1])
    path = Path(cache) / f"{Path(skymap).name.split('.')[0]}_{n}_s{seed}.glade.txt"
    if not path.exists():
        sys.path.insert(0, str(SRC))
        from piso.catalogs import read_catalog, uniform_in_volume
        from piso.localization import Localization
        from piso.pipeline import example_paths

        loc = Localization.read(str(skymap))
        cat = uniform_in_volume(loc, n, seed=seed, mass_from=read_catalog(example_paths()[1]))
        write_glade_text(cat, path)
    return str(path)


_TIMED = r"""
import json, resource, subprocess, sys, time
t = time.perf_counter()
p = subprocess.run(sys.argv[2:], capture_output=True, text=True, env=json.loads(sys.argv[1]))
wall = time.perf_counter() - t
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime, "peak_mb": ru.ru_maxrss / 1024,
                  "rc": p.returncode,
                  "stderr": p.stderr[-2000:], "stdout": p.stdout[-4000:]}))
"""


def timed(cmd, env):
    """Run ``cmd`` from a fresh grandchild: wall time, peak RSS (MB), exit status, output."""
    out = subprocess.run([sys.executable, "-c", _TIMED, json.dumps(env), *cmd],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def ligo_read(skymap, env):
    """ligo.skymap's read_sky_map(moc=True): whole process and the call alone."""
    code = ("import time; t0 = time.perf_counter(); from ligo.skymap.io import read_sky_map; "
            "t = time.perf_counter(); m = read_sky_map(%r, moc=True); "
            "print(time.perf_counter() - t, len(m))" % str(skymap))
    r = timed([sys.executable, "-c", code], env)
    if r["rc"]:
        return {"error": r["stderr"].strip().splitlines()[-1:]}
    call = float(r["stdout"].split()[0])
    return {"wall_s": r["wall_s"], "cpu_s": r["cpu_s"], "call_s": call, "peak_mb": r["peak_mb"]}


def plan_summary(path):
    """Pointings, galaxies and probability of a written plan (JSON)."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    s = doc.get("summary", doc)
    out = {k: s.get(k) for k in ("n_pointings", "n_galaxies", "probability", "total_slew_s", "block_used_s",
                                 "budget_s")}
    rounds = s.get("replan_iterations") or []  # the selections observe made, and why it stopped
    out.update(replan_rounds=len(rounds), replan_stop=rounds[-1].get("stop") if rounds else None)
    return out


def run_case(name, telescope, args, env, tmp):
    skymap, n = CASES[name]
    cat = catalog_for(skymap, n, args.cache)
    out = Path(tmp) / f"{name}-{telescope.replace(' ', '')}.json"
    if out.exists():
        out.unlink()
    cmd = [PISO, "plan", str(skymap), "--catalog", cat, *TELESCOPES[telescope],
           "--time", "7.5h", "-q", "--force", "-o", str(out), *args.extra]
    runs = [timed(cmd, env) for _ in range(args.repeat)]
    best = min(runs, key=lambda r: r["wall_s"])
    row = {"case": name, "telescope": telescope, "wall_s": best["wall_s"], "cpu_s": best["cpu_s"],
           "walls_s": [r["wall_s"] for r in runs], "peak_mb": best["peak_mb"], "rc": best["rc"]}
    if best["rc"]:
        row["error"] = (best["stderr"].strip().splitlines() or ["?"])[-1]
    row.update(plan_summary(out))
    return row


def gwemopt_note(args):
    if not PEERS_PY.exists():
        return f"gwemopt skipped: no peers venv at {PEERS_PY} (see benchmarks/peers/)."
    if not args.gwemopt:
        return "gwemopt not run (--no-gwemopt)."
    return ("gwemopt: 0.4.2 from the peers venv (`benchmarks/peers/gwemopt_driver.py`), galaxy mode "
            "(`--tilesType galaxy --doSchedule --ignore_observability`, grade S) on the same galaxies, square "
            "FOV of the area of the beam's 10 % cut disc, one exposure for every pointing (the on-axis time "
            "reaching the region's probability-weighted 90th-percentile distance, as `run_all.py`), the same "
            f"7.5 h budget; whole process (import + catalog + tiling + schedule), timeout {args.gwemopt_timeout:.0f} s; "
            f"results cached in `{args.cache}` by inputs, so a cached run shows the time it took when it ran. "
            f"Catalogs above {args.gwemopt_max_galaxies:.0e} galaxies are not run: a trial on S190425z with 1e5 "
            "galaxies (12:04 UTC, load ~13) was still in gwemopt's 'Generating galaxy struct' after 28 min wall "
            "(177 s CPU, 750 MB) and was stopped.")


def gwemopt_case(name, telescope, args, cached_only=False):
    """gwemopt's galaxy mode on the case's galaxies (whole process), cached by inputs
    (``cached_only``: the cached result or None)."""
    import hashlib

    skymap, n = CASES[name]
    if n != "50MGC" and n > args.gwemopt_max_galaxies:
        return {"status": f"not run: {n:.0e} galaxies > --gwemopt-max-galaxies", "wall_s": 0.0}
    cat = catalog_for(skymap, n, args.cache)
    key = hashlib.sha1(f"{skymap}|{cat}|{os.path.getsize(cat)}|{telescope}|v1".encode()).hexdigest()[:16]
    done = Path(args.cache) / f"gwemopt-{key}.json"
    if done.exists():
        return json.loads(done.read_text())
    if cached_only:
        return None
    sys.path.insert(0, str(SRC))
    sys.path.insert(0, str(HERE))
    from run_all import peer_galaxy_table, peer_setup

    from piso.pipeline import PlanRequest, prepare

    tel = TELESCOPES[telescope]
    inputs = prepare(PlanRequest(skymap=str(skymap), catalog=cat, telescope=tel[1], band=tel[3]))
    budget = 7.5 * 3600
    exposure, fov, _ = peer_setup(inputs, budget, inputs.problem)
    with tempfile.TemporaryDirectory() as tmp:
        gpath, opath = Path(tmp) / "galaxies.ecsv", Path(tmp) / "out.json"
        peer_galaxy_table(inputs.catalog).write(gpath, format="ascii.ecsv")
        cmd = ["timeout", str(int(args.gwemopt_timeout)), str(PEERS_PY), str(HERE / "peers" / "gwemopt_driver.py"),
               str(skymap), str(gpath), str(opath), "--fov-deg", f"{fov:.5f}", "--exposure-s", f"{exposure:.0f}",
               "--budget-s", f"{budget:.0f}"]
        r = timed(cmd, dict(os.environ))
        out = {"wall_s": r["wall_s"], "cpu_s": r["cpu_s"], "peak_mb": r["peak_mb"], "rc": r["rc"],
               "galaxies": len(inputs.catalog), "fov_deg": fov, "exposure_s": exposure,
               "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
               "load": " ".join(f"{x:.1f}" for x in os.getloadavg())}
        if opath.exists():
            res = json.loads(opath.read_text())
            out.update(status=res["status"], n_pointings=len(res["pointings"]), inner_wall_s=res["wall_s"])
        else:
            out.update(status="timed out" if r["rc"] == 124 else
                       "failed: " + " | ".join((r["stderr"] or r["stdout"]).strip().splitlines()[-2:]))
    done.write_text(json.dumps(out))
    return out


def _target(case, telescope, lig):
    base = 5.0 if (case in DENSE or telescope.startswith("MeerKAT")) else 3.0
    return f"{base:.0f}" + (f"; {1.5 * lig['wall_s'] + 1:.1f}" if lig and "wall_s" in lig else "")


def _gw_cell(row):
    g = row.get("gwemopt")
    if not g:
        return ""
    if g.get("status", "").startswith("not run"):
        return g["status"].split(" >")[0]
    if g.get("status") != "ok":
        return f"{g.get('status', '?')[:60]} after {g['wall_s']:.0f} s"
    return f"{g['wall_s']:.1f} / {g['cpu_s']:.1f}, {g['peak_mb']:.0f}, {g.get('n_pointings')}"


_FIXED = r"""
import json, sys, time
c = time.process_time
out = {}
t = c()
import piso.cli.plan  # noqa: F401
from piso.pipeline import PlanRequest, footprint_probability, prepare
from piso.search.network import parse_telescope  # noqa: F401 (what a one-telescope plan imports)
out["imports"] = c() - t
t = c()
inp = prepare(PlanRequest(skymap=sys.argv[1], catalog=sys.argv[2]))
out["prepare"] = c() - t
t = c()
from piso.calibrators import CalibratorSettings, flux_candidates, phase_candidates, resolve_settings
from piso.telescopes import get_telescope
tel = get_telescope("vla")
cs = resolve_settings(CalibratorSettings(), tel, "S")
flux_candidates(tel, cs), phase_candidates(tel, cs, 3.0)
out["calibrator lists"] = c() - t
import numpy as np
k = inp.problem.index[np.argsort(-inp.problem.prob)[:250]]
t = c()
for _ in range(5):
    footprint_probability(inp.localization, inp.catalog.ra_deg[k], inp.catalog.dec_deg[k], 11.64)
out["5 x footprint_probability"] = c() - t
print(json.dumps(out))
"""


def fixed_costs(paths, repeat, cache):
    """CPU seconds of a VLA S plan's fixed costs on S190425z + 1e5 galaxies (imports, prepare,
    the calibrator lists, 5 footprint probabilities of 250 beams), each ``--piso-path`` in turn,
    ``repeat`` times; the least of each."""
    skymap, n = CASES["S190425z-1e5"]
    cat = catalog_for(skymap, n, cache)
    best = {p: {} for p in paths}
    for _ in range(repeat):
        for p in paths:
            r = subprocess.run([sys.executable, "-c", _FIXED, str(skymap), cat], capture_output=True, text=True,
                               env=dict(os.environ, PYTHONPATH=p))
            if r.returncode:
                print(p, "failed:", r.stderr.strip().splitlines()[-1:])
                continue
            for k, v in json.loads(r.stdout.strip().splitlines()[-1]).items():
                best[p][k] = min(v, best[p].get(k, float("inf")))
    for p, b in best.items():
        print(f"{p}: " + ", ".join(f"{k} {v:.3f}" for k, v in b.items()) + f"; sum {sum(b.values()):.3f} s CPU")
    return best


def markdown(rows, maps, meta, before=None):
    """The results as a Markdown table (with a ``before`` run's rows beside, if given)."""
    prev = {(r["case"], r["telescope"]): r for r in (before or {}).get("rows", [])}
    lines = [f"# `piso plan` end to end ({meta['label']})", "",
             f"{meta['when']}; load average before/after the run: {meta['load_before']} / {meta['load_after']} "
             f"(2 cores shared by 8 agents: wall times are inflated by the load, CPU times less so); "
             f"piso from `{meta['piso_path']}`; best of {meta['repeat']}.",
             "Target: whole process ≤ 3 s (dense and MeerKAT cases ≤ 5 s) and ≤ 1.5 × the ligo.skymap "
             "process + 1 s. ligo.skymap: `read_sky_map(path, moc=True)`, whole process (import + read) / the "
             "call alone.", ""]
    head = ("| case | telescope | wall s | CPU s | peak MB | ligo.skymap s (process / call) | target s | pointings "
            "| probability | gwemopt: wall / CPU s, peak MB, pointings |")
    if prev:
        head += " before: wall s | before: CPU s | before: peak MB | before: probability |"
    lines += [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        m = maps.get(r["case"], {})
        lig = f"{m['wall_s']:.2f} / {m['call_s']:.2f}" if "wall_s" in m else "-"
        if r.get("error"):
            cells = [r["case"], r["telescope"], f"failed: {r['error'][:80]}", "", "", lig, _target(r["case"], r["telescope"], m), "", "",
                     _gw_cell(r)]
        else:
            prob = r.get("probability")
            cells = [r["case"], r["telescope"], f"{r['wall_s']:.2f}", f"{r.get('cpu_s', float('nan')):.2f}",
                     f"{r['peak_mb']:.0f}", lig, _target(r["case"], r["telescope"], m), str(r.get("n_pointings", "")),
                     "" if prob is None else f"{prob:.4f}", _gw_cell(r)]
        if prev:
            p = prev.get((r["case"], r["telescope"]), {})
            pp = p.get("probability")
            cells += [f"{p['wall_s']:.2f}" if "wall_s" in p else "", f"{p['cpu_s']:.2f}" if "cpu_s" in p else "",
                      f"{p['peak_mb']:.0f}" if "peak_mb" in p else "", "" if pp is None else f"{pp:.4f}"]
        lines.append("| " + " | ".join(cells) + " |")
    if "help" in meta:
        h = meta["help"]
        lines += ["", f"`piso --help`: {h['wall_s']:.2f} s wall (runs {', '.join(f'{w:.2f}' for w in h['walls_s'])}), "
                      "target ≤ 0.5 s" + (f"; before: {before['meta']['help']['wall_s']:.2f} s" if before else "") + "."]
    lines += ["", meta["gwemopt"], "",
              "Probabilities of runs with `--start auto` differ because it follows the clock; with a fixed "
              "`--start` a plan is reproducible (the ordering stops on an effort, not the clock); the quality "
              "check (speed-ups on against off, same inputs) is `src/piso/tests/test_speed.py`.", ""]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    parser.add_argument("--telescopes", nargs="*", default=list(TELESCOPES), choices=list(TELESCOPES))
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--piso-path", default=str(SRC), help="PYTHONPATH for the piso runs")
    parser.add_argument("--label", default="this checkout")
    parser.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "piso-bench-e2e"))
    parser.add_argument("--json", help="also write the rows as JSON here")
    parser.add_argument("--markdown", help="write the Markdown table here")
    parser.add_argument("--before", help="JSON of an earlier run (--json) to show beside")
    parser.add_argument("--render", nargs="+", help="only render these JSON files (--json of runs; rows joined, "
                                                    "the first one's meta) to --markdown")
    parser.add_argument("--no-gwemopt", dest="gwemopt", action="store_false",
                        help="do not run gwemopt beside the cases (it runs when its venv exists)")
    parser.add_argument("--gwemopt-telescopes", nargs="*", default=["VLA S"], choices=list(TELESCOPES))
    parser.add_argument("--gwemopt-timeout", type=float, default=1200.0)
    parser.add_argument("--gwemopt-max-galaxies", type=float, default=2e4,
                        help="run gwemopt only on catalogs up to this size (a trial on S190425z with 1e5 galaxies "
                             "was still in 'Generating galaxy struct' after 28 min wall / 177 s CPU)")
    parser.add_argument("--only-gwemopt", action="store_true",
                        help="only run (and cache) gwemopt on the cases, e.g. ahead of the piso runs")
    parser.add_argument("--fixed-costs", nargs="+", metavar="PISO_PATH",
                        help="only time the fixed costs (imports, prepare, calibrator lists, footprints; CPU s, "
                             "least of --repeat) of these piso source folders, in turn")
    parser.add_argument("--extra", nargs=argparse.REMAINDER, default=[], help="more piso plan options")
    args = parser.parse_args(argv)
    before = json.loads(Path(args.before).read_text()) if args.before else None
    if args.fixed_costs:
        fixed_costs(args.fixed_costs, args.repeat, args.cache)
        return
    if args.render:
        runs = [json.loads(Path(p).read_text()) for p in args.render]
        rows = [r for run in runs for r in run["rows"]]
        for r in rows:  # gwemopt results run earlier (e.g. --only-gwemopt), from the cache
            if args.gwemopt and PEERS_PY.exists() and r["telescope"] in args.gwemopt_telescopes and "gwemopt" not in r:
                g = gwemopt_case(r["case"], r["telescope"], args, cached_only=True)
                if g is not None:
                    r["gwemopt"] = g
        maps = {k: v for run in runs for k, v in run["ligo_skymap"].items()}
        meta = dict(runs[0]["meta"])
        meta["gwemopt"] = gwemopt_note(args)
        if len(runs) > 1:
            meta["when"] = ", ".join(run["meta"]["when"] for run in runs)
            meta["load_before"] = ", ".join(str(run["meta"]["load_before"]) for run in runs)
            meta["load_after"] = ", ".join(str(run["meta"].get("load_after")) for run in runs)
        Path(args.markdown).write_text(markdown(rows, maps, meta, before))
        return
    Path(args.cache).mkdir(parents=True, exist_ok=True)
    if args.only_gwemopt:
        for name in args.cases:
            for telescope in args.gwemopt_telescopes:
                print(f"{name:20s} {telescope:10s} gwemopt: {_gw_cell({'gwemopt': gwemopt_case(name, telescope, args)})}",
                      flush=True)
        return
    env = dict(os.environ, PYTHONPATH=args.piso_path)
    meta = {"label": args.label, "piso_path": args.piso_path, "repeat": args.repeat,
            "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "load_before": " ".join(f"{x:.1f}" for x in os.getloadavg()),
            "gwemopt": gwemopt_note(args)}
    helps = [timed([PISO, "--help"], env) for _ in range(max(3, args.repeat))]
    meta["help"] = {"wall_s": min(h["wall_s"] for h in helps), "walls_s": [h["wall_s"] for h in helps]}
    print(f"piso --help: {meta['help']['wall_s']:.2f} s", flush=True)
    rows, maps = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.cases:
            skymap = CASES[name][0]
            if not skymap.exists():
                print(f"{name}: missing {skymap}", flush=True)
                continue
            reads = [ligo_read(skymap, env) for _ in range(args.repeat)]
            good = [r for r in reads if "wall_s" in r]
            maps[name] = min(good, key=lambda r: r["wall_s"]) if good else reads[0]
            for telescope in args.telescopes:
                row = run_case(name, telescope, args, env, tmp)
                if args.gwemopt and PEERS_PY.exists() and telescope in args.gwemopt_telescopes:
                    row["gwemopt"] = gwemopt_case(name, telescope, args)
                    print(f"{name:20s} {telescope:10s} gwemopt: {_gw_cell(row)}", flush=True)
                rows.append(row)
                m = maps[name]
                print(f"{name:20s} {telescope:10s} {row['wall_s']:6.2f} s (cpu {row['cpu_s']:.2f} s) "
                      f"{row['peak_mb']:6.0f} MB "
                      f"(runs {', '.join(f'{w:.2f}' for w in row['walls_s'])}) "
                      f"ligo.skymap {m.get('wall_s', float('nan')):.2f}/{m.get('call_s', float('nan')):.2f} s "
                      f"(cpu {m.get('cpu_s', float('nan')):.2f}) "
                      f"ptg {row.get('n_pointings')} gal {row.get('n_galaxies')} p {row.get('probability')} "
                      f"slew {row.get('total_slew_s')} s, block {row.get('block_used_s')} of {row.get('budget_s')} s, "
                      f"{row.get('replan_rounds')} selection(s) ({row.get('replan_stop')})"
                      f"{'  ERROR ' + row['error'] if row.get('error') else ''}", flush=True)
                if args.json:  # after every row, so that an interrupted run keeps what it measured
                    meta["load_after"] = " ".join(f"{x:.1f}" for x in os.getloadavg()) + " (partial)"
                    Path(args.json).write_text(json.dumps({"meta": meta, "rows": rows, "ligo_skymap": maps}, indent=1))
    meta["load_after"] = " ".join(f"{x:.1f}" for x in os.getloadavg())
    print(meta["gwemopt"])
    if args.json:
        Path(args.json).write_text(json.dumps({"meta": meta, "rows": rows, "ligo_skymap": maps}, indent=1))
    if args.markdown:
        Path(args.markdown).write_text(markdown(rows, maps, meta, before))


if __name__ == "__main__":
    main()
