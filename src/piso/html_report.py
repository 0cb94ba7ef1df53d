"""One self-contained HTML page per plan: what an observer checks before submitting a block.

:func:`html_report` returns the page as a string: the summary, the figures
(:func:`piso.plot.plot_sky`, :func:`~piso.plot.plot_timeline`,
:func:`~piso.plot.plot_cumulative`) embedded as base64 PNG, sortable tables of
the target pointings and of every scan, the calibrators, the warnings and the
unverified facts the plan rests on, and relative links to the export files.
The page loads nothing: no external script, style, font or image, and its
Content-Security-Policy forbids any network request (``default-src 'none'``).
Sorting is a few lines of inline JavaScript; without JavaScript the tables
are still in observing order.
"""

from __future__ import annotations

import base64
import html
import io
import os
import warnings
from pathlib import Path

import numpy as np

from . import planview
from .errors import PisoError

__all__ = ["html_report", "write_html_report", "find_exports", "CSP"]

#: The page's Content-Security-Policy: inline style and script, data: images, nothing else.
CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'"

#: Suffixes of export files looked for beside a plan.
EXPORT_SUFFIXES = (".txt", ".yaml", ".yml", ".csv", ".sch", ".mos", ".json", ".ecsv", ".xml", ".pdf",
                   ".png", ".svg")

_STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:1.5em auto;max-width:1250px;
 padding:0 1em;color:#222;line-height:1.35}
h1{font-size:1.45em;margin-bottom:.2em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ccc}
.sub{color:#555;margin-top:0}
table{border-collapse:collapse;font-size:.82em;margin:.4em 0}
td,th{border:1px solid #ddd;padding:2px 6px;text-align:right;white-space:nowrap}
th{background:#f2f2f2;position:sticky;top:0}
table.kv td:first-child{text-align:left;font-weight:600;background:#fafafa}
table.kv td{text-align:left;white-space:normal}
td.l,th.l{text-align:left}
table.sortable th{cursor:pointer;user-select:none}
table.sortable th[aria-sort=ascending]::after{content:" \\25B2"}
table.sortable th[aria-sort=descending]::after{content:" \\25BC"}
tr.flux td{background:#fff7d6}tr.phase td{background:#e9f7e9}tr.calibrator td{background:#eee}
.scroll{max-height:34em;overflow:auto;border:1px solid #ddd;display:inline-block;max-width:100%}
figure{margin:.6em 0}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:.85em;color:#555}
pre{background:#f6f6f6;padding:.6em;border:1px solid #ddd;font-size:.85em}
ul.warn li{color:#8a4b00}ul.unv li{color:#444}code{font-size:.9em}
"""

_SCRIPT = r"""
(function(){
  function key(td){var v=td.getAttribute('data-v');if(v===null)v=td.textContent.trim();
    var n=parseFloat(v);return (v!==''&&isFinite(n)&&/^[-+0-9.eE]+$/.test(v))?n:v.toLowerCase();}
  function sortBy(table,col,dir){
    var body=table.tBodies[0],rows=Array.prototype.slice.call(body.rows);
    rows.sort(function(a,b){var x=key(a.cells[col]),y=key(b.cells[col]);
      if(typeof x!==typeof y){x=String(x);y=String(y);}
      return (x<y?-1:x>y?1:0)*dir;});
    rows.forEach(function(r){body.appendChild(r);});
    Array.prototype.forEach.call(table.tHead.rows[0].cells,function(th,i){
      if(i===col)th.setAttribute('aria-sort',dir>0?'ascending':'descending');else th.removeAttribute('aria-sort');});
  }
  window.pisoSort=sortBy;
  document.querySelectorAll('table.sortable').forEach(function(t){
    Array.prototype.forEach.call(t.tHead.rows[0].cells,function(th,i){
      th.title='click to sort';
      th.addEventListener('click',function(){
        sortBy(t,i,th.getAttribute('aria-sort')==='ascending'?-1:1);});});});
})();
"""


def _e(x):
    return html.escape(str(x), quote=True)


def _num(v, fmt):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "", ""
    if not np.isfinite(v):
        return "", ""
    return format(v, fmt), repr(v)


def _png(fig, dpi):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _hms(seconds):
    try:
        s = int(round(float(seconds)))
    except (TypeError, ValueError):
        return ""
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h:d}h{m:02d}m{s:02d}s" if h else f"{m:d}m{s:02d}s"


def find_exports(plan_path, report_path=None):
    """Files beside a plan that share its name stem (``plan.txt`` next to ``plan.ecsv``), sorted."""
    plan_path = Path(plan_path)
    stem = plan_path.name.split(".")[0]
    out = []
    for f in sorted(plan_path.parent.glob(f"{stem}*")):
        if f == plan_path or not f.is_file() or f.suffix.lower() not in EXPORT_SUFFIXES:
            continue
        if report_path is not None and f.resolve() == Path(report_path).resolve():
            continue
        if f.name.split(".")[0] != stem:
            continue
        out.append(f)
    return out


def _summary_rows(plan):
    s = plan.summary or {}
    st = s.get("settings") or {}
    reg = s.get("region") or {}
    start, end = planview.block_edges(plan)
    tg = planview.targets(plan)
    rows = [("event", s.get("event", "")),
            ("method", s.get("method", "")),
            ("telescope / band", f"{_telescope(s.get('telescope', ''))} {s.get('band', '')}"
             + (f" ({st['frequency_ghz']:.3g} GHz)" if isinstance(st.get("frequency_ghz"), (int, float)) else "")),
            ("beam", f"{st.get('beam', '')}; cut at {st.get('beam_cutoff', float('nan')):.0%} power, radius "
             f"{st.get('beam_cut_radius_arcmin', float('nan')):.2f}′" if st.get("beam") else "")]
    if reg:
        rows.append(("region", f"{reg.get('level', 0.9):.0%} volume: {reg.get('n_galaxies', '?')} galaxies, "
                     f"{reg.get('area_deg2', float('nan')):,.1f} deg², {reg.get('distance_mean_mpc', float('nan')):.0f}"
                     f" ± {reg.get('distance_std_mpc', float('nan')):.0f} Mpc"))
    if start is not None:
        rows.append(("block", f"{start.isot[:19]} to {end.isot[:19] if end is not None else '?'} UTC"
                     + (f"; last scan ends {str(s['end_utc'])[:19]}" if s.get("end_utc") else "")))
    sc = planview.scans(plan)
    ncal = sum(not x.is_target for x in sc)
    rows += [("scans", f"{len(sc)}: {len(sc) - ncal} target scans of {len(tg)} pointings, {ncal} calibrator scans"),
             ("galaxies covered", str(plan.n_galaxies)),
             ("probability covered", f"{plan.probability:.4f} (galaxy-weighted share of the catalog "
                                     "galaxies in the map)"),
             ("time on source", f"{_hms(sum(p.exposure_s for p in tg))} on targets"
              + (f" of {_hms(s['time_budget_s'])} budget" if s.get("time_budget_s") else ""))]
    if "total_slew_deg" in s:
        rows.append(("slews", f"{s['total_slew_deg']:,.1f}° on the sky, {_hms(s.get('total_slew_s', 0))}; "
                              f"idle {_hms(s.get('idle_s', 0))}"))
    if s.get("skymap"):
        rows.append(("sky map", Path(str(s["skymap"])).name))
    if s.get("catalog"):
        rows.append(("catalog", f"{Path(str(s['catalog'])).name} ({s.get('catalog_name', '')})"))
    if s.get("piso_version"):
        rows.append(("piso", s["piso_version"]))
    return [(k, v) for k, v in rows if v not in ("", None)]


def _telescope(name):
    from .plot import telescope_name

    return telescope_name(name) if name else ""


def _paste_text(plans, other):
    """A few plain lines a team can paste into its alert channel."""
    from . import plot

    lines = []
    for plan in plans:
        s = plan.summary or {}
        start, end = planview.block_edges(plan)
        tg = planview.targets(plan)
        head = f"{plot._event_name(plan, None)} — {plot._instrument(plan)} — {plot.method_label(plan)}"
        if plot._epoch_label(plan):
            head += f" ({plot._epoch_label(plan)})"
        lines.append(head)
        if start is not None:
            lines.append(f"  block {start.isot[:16]} to {end.isot[:16] if end is not None else '?'} UTC")
        ncal = sum(not x.is_target for x in planview.scans(plan))
        lines.append(f"  {len(tg)} pointings ({plan.n_galaxies} galaxies), {ncal} calibrator scans, "
                     f"probability {plan.probability:.3f}"
                     + (f", slew {s['total_slew_deg']:.0f} deg" if "total_slew_deg" in s else ""))
        if tg:
            lines.append(f"  first target {tg[0].name} at RA {tg[0].ra_deg:.4f} Dec {tg[0].dec_deg:+.4f} deg")
    if other is not None:
        lines.append(f"  ({plot.method_label(other)} for comparison: {len(planview.targets(other))} pointings, "
                     f"probability {other.probability:.3f})")
    return "\n".join(lines)


def _kv_table(rows):
    body = "".join(f"<tr><td>{_e(k)}</td><td>{_e(v)}</td></tr>" for k, v in rows)
    return f'<table class="kv">{body}</table>'


def _table(tid, header, rows, row_classes=None):
    """A sortable table; ``rows`` hold (text, sort value or None, css class or '') cells."""
    head = "".join(f'<th class="{c}">{_e(h)}</th>' for h, c in header)
    out = []
    for i, r in enumerate(rows):
        cls = f' class="{row_classes[i]}"' if row_classes else ""
        cells = "".join(f'<td class="{c}"' + (f' data-v="{_e(v)}"' if v not in (None, "") else "")
                        + f">{_e(t)}</td>" for t, v, c in r)
        out.append(f"<tr{cls}>{cells}</tr>")
    return (f'<div class="scroll"><table class="sortable" id="{tid}"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(out)}</tbody></table></div>')


def _pointings_table(tid, plan):
    header = [("#", ""), ("name", "l"), ("RA (deg)", ""), ("Dec (deg)", ""), ("exposure (s)", ""),
              ("galaxies", ""), ("probability", ""), ("beam prob.", ""), ("cum. prob.", ""), ("start (UTC)", "l"),
              ("galaxy ids", "l")]
    rows, cum = [], 0.0
    first = {}
    for s in planview.scans(plan):
        if s.is_target and s.pointing is not None:
            first.setdefault(s.pointing.name, str((s.extra or {}).get("start_utc") or ""))
    for i, p in enumerate(planview.targets(plan)):
        cum += p.probability
        ids = " ".join(map(str, p.galaxies.get("id", [])))
        start = first.get(p.name, "")[:19]
        rows.append([(str(i + 1), i + 1, ""), (p.name, None, "l"), (*_num(p.ra_deg, ".5f"), ""),
                     (*_num(p.dec_deg, "+.5f"), ""), (*_num(p.exposure_s, ".0f"), ""),
                     (str(p.n_galaxies), p.n_galaxies, ""), (*_num(p.probability, ".3e"), ""),
                     (*_num(p.beam_probability, ".3e"), ""), (*_num(cum, ".4f"), ""), (start, None, "l"),
                     (ids if len(ids) < 120 else ids[:117] + "…", None, "l")])
    return _table(tid, header, rows)


def _scans_table(tid, plan):
    header = [("scan", ""), ("name", "l"), ("kind", "l"), ("RA (deg)", ""), ("Dec (deg)", ""),
              ("start (UTC)", "l"), ("stop (UTC)", "l"), ("on source (s)", ""), ("az (deg)", ""),
              ("el (deg)", ""), ("slew (deg)", ""), ("slew (s)", ""), ("wait (s)", ""), ("set-up (s)", ""),
              ("galaxies", ""), ("probability", "")]
    rows, classes = [], []
    for s in planview.scans(plan):
        e = s.extra or {}
        rows.append([(str(s.number), s.number, ""), (s.name, None, "l"), (s.kind, None, "l"),
                     (*_num(s.ra_deg, ".5f"), ""), (*_num(s.dec_deg, "+.5f"), ""),
                     (str(e.get("start_utc") or "")[:19], None, "l"),
                     (str(e.get("stop_utc") or "")[:19], None, "l"),
                     (*_num(s.exposure_s, ".0f"), ""), (*_num(s.az_start_deg, ".1f"), ""),
                     (*_num(s.el_start_deg, ".1f"), ""), (*_num(s.slew_deg, ".2f"), ""),
                     (*_num(s.slew_s, ".0f"), ""), (*_num(s.wait_s, ".0f"), ""), (*_num(s.setup_s, ".0f"), ""),
                     (str(s.n_galaxies), s.n_galaxies, ""), (*_num(s.probability, ".3e"), "")])
        classes.append("target" if s.is_target else s.kind if s.kind in ("flux", "phase") else "calibrator")
    return _table(tid, header, rows, classes)


def _calibrators_table(tid, plan):
    header = [("name", "l"), ("kind", "l"), ("RA (deg)", ""), ("Dec (deg)", ""), ("scans", ""),
              ("flux (Jy)", ""), ("code", "l"), ("catalog", "l"), ("aliases", "l")]
    rows = []
    for c in planview.calibrators(plan):
        rows.append([(c["name"], None, "l"), (c.get("kind", ""), None, "l"), (*_num(c.get("ra_deg"), ".5f"), ""),
                     (*_num(c.get("dec_deg"), "+.5f"), ""), (str(c.get("n_scans", "")), c.get("n_scans"), ""),
                     (*_num(c.get("flux_jy"), ".2f"), ""), (str(c.get("code") or ""), None, "l"),
                     (str(c.get("catalog") or ""), None, "l"), (str(c.get("aliases") or ""), None, "l")])
    return _table(tid, header, rows) if rows else "<p>No calibrators in this plan.</p>"


def _figure_html(fid, b64, caption):
    return (f'<figure><img id="{fid}" class="figure" alt="{_e(caption)}" '
            f'src="data:image/png;base64,{b64}"><figcaption>{_e(caption)}</figcaption></figure>')


def html_report(plans, *, other=None, localization=None, exports=(), report_dir=".", dpi=100,
                title=None):
    """The HTML page of one or more plans (e.g. one per epoch), as a string.

    Parameters
    ----------
    plans : Plan or list of Plan
        The plans to report; each gets its summary, sky view and tables, the
        timeline and cumulative curves have one panel/curve each.
    other : Plan, optional
        A comparison plan (galaxy-ranked) overlaid on the first plan's sky view
        and curves.
    localization : Localization, optional
        The sky map (default: the one each plan names, if readable).
    exports : sequence of path
        Files to link to; links are relative to ``report_dir``.
    dpi : int
        Resolution of the embedded figures.

    Returns
    -------
    str
    """
    from . import plot

    plans = list(plans) if isinstance(plans, (list, tuple)) else [plans]
    if not plans:
        raise PisoError("no plan to report")
    first = plans[0]
    event = plot._event_name(first, None)
    title = title or f"{event}: {' + '.join(plot.method_label(p) for p in plans)} — {plot._instrument(first)}"
    parts = [f"<h1>{_e(title)}</h1>"]
    start, _ = planview.block_edges(first)
    parts.append(f'<p class="sub">piso plan report{" · block starts " + start.isot[:16] + " UTC" if start else ""}'
                 f' · {len(plans)} plan{"s" if len(plans) > 1 else ""}'
                 + (f" · compared with {plot.method_label(other)}" if other is not None else "") + "</p>")
    parts.append('<h2 id="paste">For the alert channel</h2>')
    parts.append(f'<pre id="paste-text">{_e(_paste_text(plans, other))}</pre>')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for k, plan in enumerate(plans):
            tag = f"p{k + 1}"
            label = plot.method_label(plan) + (f" ({plot._epoch_label(plan)})" if plot._epoch_label(plan) else "")
            parts.append(f'<h2 id="{tag}-summary">{_e(label)}: summary</h2>')
            parts.append(_kv_table(_summary_rows(plan)))
            loc = localization if localization is not None else _try_localization(plan)
            if plan.pointings:
                fig = plot.plot_sky(plan, loc, other=other if k == 0 else None)
                parts.append(_figure_html(f"{tag}-sky", _png(fig, dpi),
                                          f"Sky view of {label}: beams, slew path and scan numbers"))
            parts.append(f'<h2 id="{tag}-pointings">{_e(label)}: target pointings</h2>')
            parts.append(_pointings_table(f"{tag}-pointings-table", plan))
            parts.append(f'<h2 id="{tag}-scans">{_e(label)}: scans in observing order</h2>')
            parts.append(_scans_table(f"{tag}-scans-table", plan))
            parts.append(f'<h2 id="{tag}-calibrators">{_e(label)}: calibrators</h2>')
            parts.append(_calibrators_table(f"{tag}-calibrators-table", plan))
        everything = plans + ([other] if other is not None else [])
        parts.append('<h2 id="timeline">Timeline</h2>')
        parts.append(_figure_html("timeline-figure", _png(plot.plot_timeline(everything), dpi),
                                  "Elevation of every scan against UTC and LST"))
        parts.append('<h2 id="cumulative">Cumulative curves</h2>')
        parts.append(_figure_html("cumulative-figure", _png(plot.plot_cumulative(everything), dpi),
                                  "Cumulative probability against block time and pointings; cumulative slew"))
    warn = []
    unv = []
    for plan in plans:
        warn += [w for w in planview.warnings_of(plan) if w not in warn]
        unv += [u for u in planview.unverified_facts(plan) if u not in unv]
    parts.append('<h2 id="warnings">Warnings</h2>')
    parts.append('<ul class="warn">' + "".join(f"<li>{_e(w)}</li>" for w in warn) + "</ul>" if warn
                 else "<p>None.</p>")
    parts.append('<h2 id="unverified">Unverified facts</h2><p>Estimates ([E]) and recalled values ([R]) '
                 "the plan rests on; check them before submitting.</p>")
    parts.append('<ul class="unv">' + "".join(f"<li><code>{_e(k)}</code>: {_e(v)}</li>" for k, v in unv)
                 + "</ul>" if unv else "<p>None listed.</p>")
    parts.append('<h2 id="exports">Files</h2>')
    if exports:
        items = []
        for f in exports:
            rel = os.path.relpath(Path(f).resolve(), Path(report_dir).resolve())
            href = "/".join(_url_quote(x) for x in Path(rel).parts)
            items.append(f'<li><a href="{_e(href)}">{_e(rel)}</a></li>')
        parts.append('<ul id="export-links">' + "".join(items) + "</ul>")
    else:
        parts.append("<p>No export files given or found beside the plan.</p>")
    body = "\n".join(parts)
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f'<meta http-equiv="Content-Security-Policy" content="{CSP}">'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{_e(title)}</title><style>{_STYLE}</style></head>\n<body>\n{body}\n"
            f"<script>{_SCRIPT}</script>\n</body></html>\n")


def _url_quote(part):
    from urllib.parse import quote

    return quote(part)


def _try_localization(plan):
    path = (plan.summary or {}).get("skymap")
    if not (isinstance(path, str) and Path(path).is_file()):
        return None
    from .localization import Localization

    try:
        return Localization.read(path)
    except PisoError:
        return None


def write_html_report(path, plans, *, force=False, **kwargs):
    """Write :func:`html_report` to ``path`` atomically (an existing file needs ``force``)."""
    from .fileio import write_files

    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise PisoError(f"{path}: the report is an .html file")
    if path.exists() and not force:
        raise PisoError(f"{path} exists; use --force to overwrite")
    kwargs.setdefault("report_dir", path.parent)
    text = html_report(plans, **kwargs)
    write_files({path: text}, force=force)
    return path
