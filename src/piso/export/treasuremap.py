"""Planned pointings for the Gravitational Wave Treasure Map (https://treasuremap.space).

The JSON is the body of a pointings POST: ``{"graceid": ..., "pointings": [...]}``, one
object per target pointing with the fields of the Treasure Map's ``Pointing`` (as in the
public ``gwtm-api`` client and the server's pointing schema, read 2026-12):

``ra``, ``dec``
    ICRS degrees of the beam centre.
``instrumentid``
    The Treasure Map's integer id of the instrument, when given (``ids={"vla": N}``); the
    server requires an integer. piso does not know the ids: look them up on the Treasure
    Map (instruments page) and pass them. ``instrument`` (piso's telescope name) is kept
    beside it for people; the server ignores it.
``time``
    Planned start of the pointing's first scan, UTC, ``%Y-%m-%dT%H:%M:%S.%f``.
``status``
    ``"planned"``.
``depth``, ``depth_unit``
    The detection limit of the pointing in Jy (``snr`` times the band's thermal rms after
    the pointing's time on source, ``σ = rms_sqrt_time/√t``), ``"flux_jy"``; the band's
    sensitivity figures are estimates ([E] in the telescope profile). ``null`` if the band
    has no sensitivity figure.
``band``
    The Treasure Map bandpass name from the band's centre frequency: ``VHF`` (< 300 MHz),
    ``UHF`` (< 1 GHz), ``L`` (1-2 GHz), ``S`` (2-4), ``C`` (4-8), ``X`` (8-12), else ``other``.
``pos_angle``
    0.0: the primary beams are circular.

Posting (:func:`post`) is optional and off unless asked for: the token goes in the
``api_token`` header (the current server) and in the body (the older API), to a URL the
caller chooses. Nothing here runs at import or in the planner.
"""

from __future__ import annotations

import json

import astropy.units as u

from ..errors import PisoError
from ..fileio import to_plain, write_files

__all__ = ["DEFAULT_URL", "gwtm_band", "planned_pointings", "render", "write", "post"]

DEFAULT_URL = "https://treasuremap.space/api/v1/pointings"
"""Pointings endpoint of the Treasure Map (used only by :func:`post`)."""

_BANDS = ((0.3, "VHF"), (1.0, "UHF"), (2.0, "L"), (4.0, "S"), (8.0, "C"), (12.0, "X"))


def gwtm_band(frequency_ghz):
    """Treasure Map bandpass name of a radio band centred at ``frequency_ghz``."""
    f = float(frequency_ghz)
    for top, name in _BANDS:
        if f < top:
            return name
    return "other"


def _time(text):
    from astropy.time import Time

    t = Time(str(text), scale="utc")
    return t.strftime("%Y-%m-%dT%H:%M:%S.%f")


def planned_pointings(plan, *, instrument_ids=None, snr=None):
    """Treasure Map pointing objects of a scheduled plan's targets.

    Parameters
    ----------
    plan : `~piso.plan.Plan`
        A scheduled plan (its target scans have ``start_utc``). A target split into
        parts (phase-calibrator cycle) is one pointing, at its first part's time with
        the parts' total time on source.
    instrument_ids : dict, optional
        Treasure Map instrument id per telescope name (case-insensitive).
    snr : float, optional
        Detection threshold in sigma (default: the plan's ``snr`` setting, else 5).

    Returns
    -------
    list of dict
    """
    from ..telescopes import get_telescope

    s = plan.summary
    tel_name = str(s.get("telescope", ""))
    ids = {str(k).lower(): v for k, v in (instrument_ids or {}).items()}
    band = None
    try:
        band = get_telescope(tel_name).band(s.get("band", ""))
    except PisoError:
        pass
    freq = s.get("settings", {}).get("frequency_ghz")
    if freq is None and band is not None:
        freq = float(band.frequency.to_value("GHz"))
    if snr is None:
        snr = s.get("snr", s.get("settings", {}).get("snr", 5.0))
    by_name = {}
    for sc in plan.timeline():
        if sc.kind != "target":
            continue
        if not sc.start_utc:
            raise PisoError("Treasure Map pointings need a scheduled plan (times); drop --no-schedule")
        name = sc.pointing or sc.name
        if name in by_name:  # a pointing split around phase-calibrator visits: its parts add up
            by_name[name]["_exposure"] += float(sc.exposure_s)
            continue
        by_name[name] = {"ra": float(sc.ra_deg), "dec": float(sc.dec_deg), "_start": sc.start_utc,
                         "_exposure": float(sc.exposure_s)}
    prob = {p.name: float(p.probability) for p in plan.pointings}
    out = []
    for name, r in by_name.items():
        depth = None
        if band is not None and band.rms_sqrt_time is not None:
            depth = float(snr) * float(band.rms(r["_exposure"] * u.s).to_value(u.Jy))
        doc = {"ra": r["ra"], "dec": r["dec"]}
        if tel_name.lower() in ids:
            doc["instrumentid"] = int(ids[tel_name.lower()])
        doc.update(instrument=tel_name, time=_time(r["_start"]), status="planned", depth=depth,
                   depth_unit="flux_jy", band=gwtm_band(freq) if freq else "other", pos_angle=0.0)
        doc["piso"] = {"name": name, "exposure_s": r["_exposure"], "probability": prob.get(name, 0.0),
                       "epoch": s.get("epoch", {}).get("label", "")}
        out.append(doc)
    return out


def render(plans, graceid, *, instrument_ids=None, snr=None):
    """The POST body for all pointings of ``plans`` (JSON text; no token)."""
    if not graceid:
        raise PisoError("Treasure Map pointings need the event's graceid (e.g. S230518h)")
    pts = []
    for plan in plans:
        pts += planned_pointings(plan, instrument_ids=instrument_ids, snr=snr)
    return json.dumps(to_plain({"graceid": str(graceid), "pointings": pts}), indent=1, allow_nan=False) + "\n"


def write(plans, path, graceid, *, instrument_ids=None, snr=None, force=False):
    """Write :func:`render` to ``path`` atomically; returns ``[path]``."""
    return write_files({path: render(plans, graceid, instrument_ids=instrument_ids, snr=snr)}, force=force)


def post(body, api_token, *, url=DEFAULT_URL, timeout=30.0):
    """POST a :func:`render` body to the Treasure Map; returns the decoded JSON answer.

    Every pointing needs an ``instrumentid``. The token goes in the ``api_token``
    header and in the body.
    """
    import urllib.error
    import urllib.request

    if not api_token:
        raise PisoError("Treasure Map: posting needs an API token")
    doc = json.loads(body) if isinstance(body, str) else dict(body)
    missing = [p.get("instrument", "?") for p in doc.get("pointings", []) if "instrumentid" not in p]
    if missing:
        raise PisoError(f"Treasure Map: no instrument id for {', '.join(sorted(set(missing)))}; "
                        "give --gwtm-instrument NAME=ID")
    doc["api_token"] = api_token
    for p in doc["pointings"]:
        p.pop("piso", None)
        p.pop("instrument", None)
    data = json.dumps(doc).encode()
    req = urllib.request.Request(url, data=data, method="POST",
                                 headers={"Content-Type": "application/json", "api_token": api_token})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            text = r.read().decode("utf-8", "replace")
    except urllib.error.HTTPError as exc:
        detail = exc.read().decode("utf-8", "replace")[:300]
        raise PisoError(f"Treasure Map: {url} answered {exc.code}: {' '.join(detail.split())}") from None
    except (urllib.error.URLError, OSError) as exc:
        raise PisoError(f"Treasure Map: cannot reach {url}: {exc}") from None
    try:
        return json.loads(text)
    except ValueError:
        return {"text": text}
