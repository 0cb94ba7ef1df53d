"""What the figures and the HTML report read from a plan: one adapter, one place to change.

Two layouts of :class:`~piso.plan.Plan` are understood:

* plan files v2: ``plan.pointings`` are the target pointings and
  ``plan.timeline()`` the scans in observing order (kind, times, az/el,
  slews, waits, set-up; a long pointing may be split into parts);
* version 1: ``plan.pointings`` are the scans, calibrators marked by
  ``extra['kind']`` and times, az/el and slews in ``extra``.

:func:`scans` turns either into :class:`Scan` records with plain floats (NaN
when a value is absent), so the plotting code never looks at field names.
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
    """The target :class:`~piso.plan.Pointing` of a target scan (None for a calibrator)."""
    completes: bool = True
    """A target scan that is the last part of its pointing (it carries the pointing's probability)."""
    extra: dict = None
    """Further values (calibrator details, ``start_utc``/``stop_utc`` text)."""

    @property
    def is_target(self):
        return self.kind == TARGET


def block_edges(plan):
    """(start, end) of the block as astropy Time, either None when the plan is unscheduled.

    ``end`` is the start plus the budget when the summary has one (the shortened block of
    a block that ended when its region set, ``block_end``), else the summary's ``end_utc``.
    """
    s = plan.summary or {}
    start = _time(s.get("start_utc"))
    end = None
    budget = _f((s.get("block_end") or {}).get("block_s", s.get("time_budget_s", s.get("budget_s"))))
    if start is not None and np.isfinite(budget) and s.get("slew_in_budget", True):
        import astropy.units as u

        end = start + budget * u.s
    if end is None:
        end = _time(s.get("end_utc"))
    return start, end


def scans(plan):
    """The plan's scans as :class:`Scan` records, in observing order."""
    start, _ = block_edges(plan)
    timeline = getattr(plan, "timeline", None)
    raw = timeline() if callable(timeline) else plan.pointings
    texts = []
    for r in raw:
        e = getattr(r, "extra", None) or {}
        texts += [getattr(r, "start_utc", None) or e.get("start_utc") or "",
                  getattr(r, "stop_utc", None) or e.get("stop_utc") or ""]
    known = {}
    good = [t for t in texts if t and isinstance(t, str)]
    if start is not None and good:  # parse all times at once (one Time per scan is slow)
        from astropy.time import Time

        try:
            dt = (Time(sorted(set(good)), scale="utc") - start).sec
            known = dict(zip(sorted(set(good)), np.atleast_1d(dt).astype(float)))
        except ValueError:
            known = {}

    def seconds(text):
        return known.get(text, float("nan")) if text else float("nan")

    out = []
    if callable(timeline):  # plan files v2
        by_name = {p.name: p for p in plan.pointings}
        for i, s in enumerate(raw):
            kind = str(s.kind or TARGET).lower()
            e = dict(getattr(s, "extra", None) or {})
            e.update(start_utc=s.start_utc, stop_utc=s.stop_utc)
            s0 = seconds(s.start_utc)
            s1 = seconds(s.stop_utc)
            pointing = by_name.get(s.pointing or s.name) if kind == TARGET else None
            completes = kind == TARGET and int(s.part or 1) >= int(s.n_parts or 1)
            # the pointing's probability and galaxies on its last part (as the file contract says)
            prob = (pointing.probability if completes else 0.0) if pointing is not None else float(s.probability or 0)
            n_gal = (pointing.n_galaxies if completes else 0) if pointing is not None else int(s.n_galaxies or 0)
            out.append(Scan(
                number=i + 1, name=str(s.name), kind=kind, ra_deg=float(s.ra_deg), dec_deg=float(s.dec_deg),
                exposure_s=float(s.exposure_s), probability=float(prob),
                n_galaxies=int(n_gal), start_s=s0,
                stop_s=s1 if np.isfinite(s1) else s0 + float(s.exposure_s),
                slew_deg=_f(s.slew_deg), slew_s=_f(s.slew_s), wait_s=_f(s.wait_s), setup_s=_f(s.setup_s),
                el_start_deg=_f(s.el_start_deg), el_end_deg=_f(s.el_end_deg), az_start_deg=_f(s.az_start_deg),
                az_end_deg=_f(s.az_end_deg), lst_start_h=_f(s.lst_start),
                pointing=pointing, completes=completes, extra=e))
        return out
    for i, p in enumerate(raw):  # version 1: one pointing per scan
        e = p.extra or {}
        kind = kind_of(p)
        s0 = seconds(e.get("start_utc"))
        s1 = seconds(e.get("stop_utc"))
        out.append(Scan(
            number=i + 1, name=str(p.name), kind=kind, ra_deg=float(p.ra_deg),
            dec_deg=float(p.dec_deg), exposure_s=float(p.exposure_s),
            probability=float(p.probability), n_galaxies=int(p.n_galaxies),
            start_s=s0, stop_s=s1 if np.isfinite(s1) else s0 + p.exposure_s,
            slew_deg=_f(e.get("slew_deg")), slew_s=_f(e.get("slew_s")),
            wait_s=_f(e.get("wait_s")), setup_s=_f(e.get("overhead_s", e.get("setup_s"))),
            el_start_deg=_f(e.get("el_start_deg")), el_end_deg=_f(e.get("el_end_deg")),
            az_start_deg=_f(e.get("az_start_deg")), az_end_deg=_f(e.get("az_end_deg")),
            lst_start_h=_f(e.get("lst_start_h", e.get("lst_start"))),
            pointing=p if kind == TARGET else None, completes=kind == TARGET, extra=dict(e)))
    return out


def targets(plan):
    """Target pointings (no calibrators), in observing order."""
    if callable(getattr(plan, "timeline", None)):
        return list(plan.pointings)
    return [p for p in plan.pointings if not is_calibrator(p)]


def calibrators(plan):
    """One dict per calibrator used: name, kind, ra_deg, dec_deg, n_scans, and what the summary says."""
    chosen = {c.get("name"): dict(c) for c in ((plan.summary or {}).get("calibrators") or {}).get("chosen", [])}
    seen = {}
    for s in scans(plan):
        if s.is_target:
            continue
        e = s.extra or {}
        c = seen.setdefault(s.name, {"flux_jy": e.get("calibrator_flux_jy"), "code": e.get("calibrator_code"),
                                     "catalog": e.get("calibrator_catalog"),
                                     "aliases": e.get("calibrator_aliases"), **chosen.get(s.name, {}),
                                     "name": s.name, "kind": s.kind, "ra_deg": s.ra_deg, "dec_deg": s.dec_deg,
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
