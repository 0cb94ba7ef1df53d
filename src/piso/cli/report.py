"""Plain-text reports of plans for the terminal."""


def _fmt_time(seconds):
    seconds = float(seconds)
    h, rem = divmod(round(seconds), 3600)
    m, s = divmod(rem, 60)
    return f"{h:d}h{m:02d}m{s:02d}s" if h else f"{m:d}m{s:02d}s"


def summary_rows(plan):
    s = plan.summary
    reg = s.get("region", {})
    rows = [
        ("event", s.get("event", "")),
        ("telescope / band", f"{s.get('telescope', '')} {s.get('band', '')}"
                             f" ({s.get('settings', {}).get('frequency_ghz', float('nan')):.3g} GHz)"),
        ("beam", f"{s.get('settings', {}).get('beam', '')}, cut at "
                 f"{s.get('settings', {}).get('beam_cutoff', 0):.0%} power = "
                 f"{s.get('settings', {}).get('beam_cut_radius_arcmin', float('nan')):.2f}'"),
        ("region", f"{reg.get('level', 0):.0%} volume: {reg.get('n_galaxies', 0)} galaxies, "
                   f"{reg.get('area_deg2', float('nan')):.1f} deg2, "
                   f"{reg.get('distance_mean_mpc', float('nan')):.0f} +- {reg.get('distance_std_mpc', float('nan')):.0f} Mpc"),
        ("pointings", f"{s.get('n_pointings', 0)} (whole): "
                      f"{s.get('n_scans', s.get('n_pointings', 0)) - s.get('n_calibrator_scans', 0)} target scans"
                      + (f" + {s['n_calibrator_scans']} calibrator scans" if s.get("n_calibrator_scans") else "")),
        ("galaxies covered", s.get("n_galaxies", 0)),
        ("probability covered", f"{s.get('probability', 0):.4f}  (galaxy-weighted; region holds "
                                f"{reg.get('probability', float('nan')):.4f})"),
        ("2D probability in beams", f"{s.get('footprint_probability_2d', float('nan')):.4f}"),
        ("time on source", f"{_fmt_time(s.get('time_used_s', 0))} of {_fmt_time(s.get('time_budget_s', 0))}"),
    ]
    if "start_utc" in s:
        rows.append(("block", f"{str(s['start_utc'])[:19]} to {str(s.get('end_utc', ''))[:19]} UTC; "
                              f"slews {'inside' if s.get('slew_in_budget') else 'outside'} the budget"))
    if "region_probability_up" in s:
        reg_p = reg.get("probability") or float("nan")
        rows.append(("region up in the block", f"{s['region_probability_up']:.4f} of the region's "
                                               f"{reg_p:.4f} ({s['region_probability_up'] / reg_p:.0%})"
                     if reg_p == reg_p and reg_p > 0 else f"{s['region_probability_up']:.4f}"))
    if "block_used_s" in s:
        rows.append(("block used", f"{_fmt_time(s['block_used_s'])} of {_fmt_time(s.get('budget_s', 0))}: "
                                   f"targets {_fmt_time(s.get('total_exposure_s', 0))}, calibrators "
                                   f"{_fmt_time(s.get('total_calibrator_s', 0))}, slews "
                                   f"{_fmt_time(s.get('total_slew_s', 0))}, waits {_fmt_time(s.get('idle_s', 0))}"))
    if s.get("block_end"):
        rows.append(("given back", f"{_fmt_time(s['block_end']['returned_s'])} of the "
                                   f"{_fmt_time(s['block_end']['requested_s'])} requested: the region is up only "
                                   f"{_fmt_time(s['block_end']['region_up_s'])} of it"))
    if "total_slew_deg" in s:
        rows.append(("total slew", f"{s['total_slew_deg']:.1f} deg, {_fmt_time(s.get('total_slew_s', 0))}"
                                   f"; idle {_fmt_time(s.get('idle_s', 0))}"))
    cal = s.get("calibrators") or {}
    if cal.get("chosen"):
        names = ", ".join(f"{c['name']} ({c['kind']}, {c['n_scans']}x)" for c in cal["chosen"])
        rows.append(("calibrators", f"{s.get('n_calibrator_scans', 0)} scans, "
                                    f"{_fmt_time(s.get('total_calibrator_s', 0))} + setup "
                                    f"{_fmt_time(s.get('setup_s', 0))}: {names}"))
    unobs = s.get("unobservable_galaxies")
    if unobs and unobs.get("n_galaxies"):
        rows.append(("not observable", f"{unobs['n_galaxies']} galaxies of the region (probability "
                                       f"{unobs['probability']:.4f}) cannot be observed in this block"))
    if s.get("left_out"):
        rows.append(("pointings left out", ", ".join(f"{k}: {v}" for k, v in s["left_out"].items())))
    return rows


def print_plan(plan, out, *, pointings=True, summary=True):
    """Scans in observing order once scheduled (else the pointings) and the summary."""
    s = plan.summary
    if pointings:
        if plan.scheduled:
            print(f"# {s.get('method', '').upper()} plan: {len(plan.pointings)} pointings, "
                  f"{len(plan.scans)} scans in observing order", file=out)
            print(f"{'scan':12s} {'kind':6s} {'RA (deg)':>10s} {'Dec (deg)':>10s} {'time (s)':>8s} "
                  f"{'galaxies':>8s} {'prob':>9s} {'cum. prob':>9s}  {'start (UTC)':19s} {'LST':>5s} "
                  f"{'az':>6s} {'el':>5s} {'slew':>6s} {'slew s':>6s} {'wait s':>6s}", file=out)
            cum = 0.0
            for sc in plan.scans:
                cum += sc.probability
                label = sc.name + (f" {sc.part}/{sc.n_parts}" if sc.n_parts > 1 else "")
                lst = sc.lst_start
                print(f"{label:12s} {sc.kind:6s} {sc.ra_deg:10.5f} {sc.dec_deg:+10.5f} {sc.exposure_s:8.0f} "
                      f"{sc.n_galaxies:8d} {sc.probability:9.2e} {cum:9.4f}  {sc.start_utc[:19]:19s} "
                      f"{int(lst):02d}:{int(60 * (lst % 1)):02d} {sc.az_start_deg:6.1f} {sc.el_start_deg:5.1f} "
                      f"{sc.slew_deg:5.2f}d {sc.slew_s:6.0f} {sc.wait_s:6.0f}", file=out)
        else:
            print(f"# {s.get('method', '').upper()} plan: {len(plan.pointings)} pointings", file=out)
            print(f"{'name':6s} {'RA (deg)':>10s} {'Dec (deg)':>10s} {'time (s)':>9s} {'galaxies':>8s} "
                  f"{'prob':>9s} {'cum. prob':>9s}", file=out)
            cum = 0.0
            for p in plan.pointings:
                cum += p.probability
                print(f"{p.name:6s} {p.ra_deg:10.5f} {p.dec_deg:+10.5f} {p.exposure_s:9.0f} "
                      f"{p.n_galaxies:8d} {p.probability:9.2e} {cum:9.4f}", file=out)
    if summary:
        print(f"# summary ({s.get('method', '')})", file=out)
        for k, v in summary_rows(plan):
            print(f"  {k:24s} {v}", file=out)


def print_comparison(plans, out):
    """The summaries of several plans side by side."""
    names = list(plans)
    keys = ["n_pointings", "n_galaxies", "probability", "footprint_probability_2d", "time_used_s",
            "total_slew_deg", "total_slew_s"]
    labels = {"n_pointings": "pointings", "n_galaxies": "galaxies covered",
              "probability": "probability covered", "footprint_probability_2d": "2D probability in beams",
              "time_used_s": "time on source (s)", "total_slew_deg": "total slew (deg)",
              "total_slew_s": "total slew (s)"}
    print("# comparison", file=out)
    print(f"  {'':26s}" + "".join(f"{n:>14s}" for n in names), file=out)
    for k in keys:
        vals = [plans[n].summary.get(k) for n in names]
        if all(v is None for v in vals):
            continue
        cells = "".join(f"{v:14.4f}" if isinstance(v, float) and k in ("probability", "footprint_probability_2d")
                        else f"{v:14.1f}" if isinstance(v, float) else f"{v!s:>14s}" for v in vals)
        print(f"  {labels[k]:26s}{cells}", file=out)
    if "piso" in plans and "ranked" in plans:
        a, b = plans["piso"].summary["probability"], plans["ranked"].summary["probability"]
        if b > 0:
            print(f"  {'PISO gain over ranked':26s}{100 * (a - b) / b:13.1f}%", file=out)
