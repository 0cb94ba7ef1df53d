"""What the figures and the HTML report read from a plan: one adapter, one place to change.

A :class:`~piso.plan.Plan` read from disk lists its scans as pointings in
observing order; calibrator scans carry ``extra['kind']`` (``'flux'``,
``'phase'``, ...), target scans have no kind (or ``'target'``), and scheduled
plans add ``start_utc``/``stop_utc``, az/el, slews and waits to ``extra``.
:func:`scans` turns that into :class:`Scan` records with plain floats (NaN
when a value is absent), so the plotting code never looks at ``extra`` keys.
When the plan file contract changes (a separate scans table), only this module
follows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Scan", "scans", "targets", "calibrators", "is_calibrator", "block_edges",
           "elevation_limit_deg", "unverified_facts", "warnings_of"]

TARGET = "target"


def _f(value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        return float("nan")
    return value


def _time(value):
    """An ISO UTC string as astropy Time, or None."""
    if not value or not isinstance(value, str):
        return None
    from astropy.time import Time

    try:
        return Time(value, scale="utc")
    except ValueError:
        return None


def kind_of(pointing):
    """'target' or the calibrator kind ('flux', 'phase', ...) of a pointing."""
    k = (pointing.extra or {}).get("kind")
    return str(k).lower() if k else TARGET


def is_calibrator(pointing):
    return kind_of(pointing) != TARGET


@dataclass
class Scan:
    """One scan in observing order."""

    number: int
    """1-based position in the block."""
    name: str
    kind: str
    """'target' or a calibrator kind ('flux', 'phase', 'bandpass', ...)."""
    ra_deg: float
    dec_deg: float
    exposure_s: float
    """Time on source."""
    probability: float
    n_galaxies: int
    start_s: float
    """Start of the scan, seconds after the block start (NaN if unscheduled)."""
    stop_s: float
    slew_deg: float
    """Slew into this scan, degrees on the sky (NaN if unknown)."""
    slew_s: float
    wait_s: float
    """Wait before the scan (for the source to rise), s."""
    setup_s: float
    """Set-up/overhead before the scan, s."""
    el_start_deg: float
    el_end_deg: float
    az_start_deg: float
    az_end_deg: float
    lst_start_h: float
    pointing: object = None
    """The underlying :class:`~piso.plan.Pointing`."""

    @property
    def is_target(self):
        return self.kind == TARGET


def block_edges(plan):
    """(start, end) of the block as astropy Time, either None when the plan is unscheduled.

    ``end`` is the start plus the budget when the summary has one, else the
    summary's ``end_utc``.
    """
    s = plan.summary or {}
    start = _time(s.get("start_utc"))
    end = None
    budget = _f(s.get("time_budget_s", s.get("budget_s")))
    if start is not None and np.isfinite(budget) and s.get("slew_in_budget", True):
        import astropy.units as u

        end = start + budget * u.s
    if end is None:
        end = _time(s.get("end_utc"))
    return start, end


def scans(plan):
    """The plan's scans as :class:`Scan` records, in observing order."""
    start, _ = block_edges(plan)
    out = []
    for i, p in enumerate(plan.pointings):
        e = p.extra or {}
        t0, t1 = _time(e.get("start_utc")), _time(e.get("stop_utc"))
        s0 = float((t0 - start).sec) if (t0 is not None and start is not None) else float("nan")
        s1 = float((t1 - start).sec) if (t1 is not None and start is not None) else s0 + p.exposure_s
        out.append(Scan(
            number=i + 1, name=str(p.name), kind=kind_of(p), ra_deg=float(p.ra_deg),
            dec_deg=float(p.dec_deg), exposure_s=float(p.exposure_s),
            probability=float(p.probability), n_galaxies=int(p.n_galaxies),
            start_s=s0, stop_s=s1, slew_deg=_f(e.get("slew_deg")), slew_s=_f(e.get("slew_s")),
            wait_s=_f(e.get("wait_s")), setup_s=_f(e.get("overhead_s", e.get("setup_s"))),
            el_start_deg=_f(e.get("el_start_deg")), el_end_deg=_f(e.get("el_end_deg")),
            az_start_deg=_f(e.get("az_start_deg")), az_end_deg=_f(e.get("az_end_deg")),
            lst_start_h=_f(e.get("lst_start_h")), pointing=p))
    return out


def targets(plan):
    """Target pointings (no calibrators), in observing order."""
    return [p for p in plan.pointings if not is_calibrator(p)]


def calibrators(plan):
    """One dict per calibrator used: name, kind, ra_deg, dec_deg, n_scans, and what the summary says."""
    chosen = {c.get("name"): dict(c) for c in ((plan.summary or {}).get("calibrators") or {}).get("chosen", [])}
    seen = {}
    for p in plan.pointings:
        if not is_calibrator(p):
            continue
        c = seen.setdefault(p.name, {**chosen.get(p.name, {}), "name": p.name, "kind": kind_of(p),
                                     "ra_deg": float(p.ra_deg), "dec_deg": float(p.dec_deg),
                                     "n_scans": 0})
        c["n_scans"] += 1
    for name, c in chosen.items():  # listed but never scanned
        seen.setdefault(name, {**c, "ra_deg": float("nan"), "dec_deg": float("nan")})
    return list(seen.values())


def elevation_limit_deg(plan):
    """The elevation limit the block was scheduled with (summary, else the telescope profile), or None."""
    s = plan.summary or {}
    for key in ("elevation_limit_deg", "min_elevation_deg"):
        v = _f(s.get(key, (s.get("settings") or {}).get(key)))
        if np.isfinite(v):
            return v
    name = s.get("telescope")
    if not name:
        return None
    try:
        from .telescopes import get_telescope

        return float(get_telescope(str(name)).elevation_limit.to_value("deg"))
    except Exception:  # an unknown or user profile that is gone: no line drawn
        return None


def _tagged(obj, path=""):
    """(where, text) of every string in a nested summary that carries an [E] or [R] tag."""
    import re

    tag = re.compile(r"\[[A-Z0-9]*[ER][A-Z0-9]*\]")
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _tagged(v, f"{path}.{k}" if path else str(k))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from _tagged(v, f"{path}[{i}]")
    elif isinstance(obj, str) and tag.search(obj):
        yield path, obj


def unverified_facts(plan):
    """Facts the plan rests on that are estimates or recalled, as (what, source) pairs.

    The summary's own ``unverified`` list if it has one, every ``[E]``/``[R]``-tagged
    source string in the summary, and the telescope profile's unverified fields.
    """
    s = plan.summary or {}
    out = []
    given = s.get("unverified")
    if isinstance(given, dict):
        out += [(str(k), str(v)) for k, v in given.items()]
    elif isinstance(given, (list, tuple)):
        out += [(str(v), "") if not isinstance(v, (list, tuple)) else (str(v[0]), " ".join(map(str, v[1:])))
                for v in given]
    out += [(k, v) for k, v in _tagged({k: v for k, v in s.items() if k != "unverified"})]
    name = s.get("telescope")
    if name:
        try:
            from .telescopes import get_telescope

            tel = get_telescope(str(name))
            band = str(s.get("band") or "")
            for field in tel.unverified:
                if field.startswith("bands.") and band and not field.startswith(f"bands.{band}."):
                    continue
                src = _profile_source(tel, field)
                out.append((f"telescope {tel.name}: {field}", src))
        except Exception:
            pass
    seen, unique = set(), []
    for k, v in out:
        if (k, v) not in seen:
            seen.add((k, v))
            unique.append((k, v))
    return unique


def _profile_source(tel, field):
    if field.startswith("bands."):
        _, band, key = field.split(".", 2)
        try:
            return str(tel.band(band).sources.get(key, ""))
        except Exception:
            return ""
    return str(tel.sources.get(field, ""))


def warnings_of(plan):
    """Human-readable warnings from the summary: its ``warnings``/``notes``, what was left out."""
    s = plan.summary or {}
    out = []
    for key in ("warnings", "notes"):
        v = s.get(key)
        if isinstance(v, str) and v:
            out.append(v)
        elif isinstance(v, (list, tuple)):
            out += [str(x) for x in v if x]
    cal = s.get("calibrators") or {}
    out += [f"calibrators: {x}" for x in cal.get("notes", []) if x]
    left = s.get("left_out") or {}
    if isinstance(left, dict):
        for reason, n in left.items():
            out.append(f"left out ({reason}): {n}")
    un = s.get("unobservable_galaxies") or {}
    if isinstance(un, dict) and un.get("n_galaxies"):
        out.append(f"{un['n_galaxies']} galaxies (probability {_f(un.get('probability')):.3f}) "
                   "were unobservable in the block and removed before planning")
    return out
