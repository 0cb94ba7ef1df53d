"""Trigger criteria and the alert configuration file (TOML).

A notice is planned only if it passes every criterion set; the first that fails is
reported on one line. Criteria left out of the file are not applied. The
configuration file also names the galaxy catalog, the output folder, the
telescopes with their ``piso plan`` options and the Kafka credentials::

    [alerts]
    out = "alerts"
    catalog = "glade+"

    [criteria]
    significant = true
    max_far = "1/yr"
    min_has_ns = 0.5

    [[telescope]]
    telescope = "vla"
    band = "S"
    time = "2h"
    export = ["vla-opt"]

(:data:`EXAMPLE_CONFIG` is the full commented example, ``piso alert --write-config``.)
"""

import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import astropy.units as u
import numpy as np

from ..errors import PisoError
from ..units import parse_quantity

__all__ = ["Criteria", "TelescopeSetup", "KafkaSettings", "AlertConfig", "load_config", "EXAMPLE_CONFIG",
           "Verdict", "check_notice", "check_skymap", "observable_fraction"]


def _far(text, name):
    """A rate from ``'1/yr'``, ``'2 / month'``, ``'3e-8 Hz'`` or a Quantity, in Hz."""
    if isinstance(text, u.Quantity):
        q = text
    else:
        m = re.fullmatch(r"\s*([-+0-9.eE]+)\s*/\s*([A-Za-z]+)\s*", str(text))
        try:
            q = float(m.group(1)) / u.Unit(m.group(2)) if m else u.Quantity(str(text))
        except (ValueError, TypeError):
            raise PisoError(f"{name}: cannot read {text!r} as a rate (e.g. '1/yr' or '3e-8 Hz')") from None
    try:
        return q.to(u.Hz)
    except u.UnitConversionError:
        raise PisoError(f"{name}: {text!r} is not a rate (e.g. '1/yr')") from None


def _fraction(value, name):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise PisoError(f"{name}: {value!r} is not a number between 0 and 1") from None
    if not 0 <= x <= 1:
        raise PisoError(f"{name}: {value!r} is not between 0 and 1")
    return x


@dataclass
class Criteria:
    """When a notice is worth a radio search. None means "not applied"."""

    significant: bool = False
    """Plan only notices LVK marks significant (``event.significant``)."""
    max_far: u.Quantity | None = None
    """Largest false-alarm rate (e.g. ``1/yr``)."""
    min_has_ns: float | None = None
    """Smallest probability that a neutron star is involved (``properties.HasNS``)."""
    min_bns_nsbh: float | None = None
    """Smallest BNS + NSBH classification probability."""
    max_distance: u.Quantity | None = None
    """Largest posterior mean distance (the sky map's DISTMEAN)."""
    max_area: u.Quantity | None = None
    """Largest 90 % credible area."""
    min_observable: float | None = None
    """Smallest share of the 90 % region's probability observable from a telescope within
    ``observable_within`` of the plan time (a telescope below it is skipped)."""
    observable_within: u.Quantity = 24 * u.h
    """Window for ``min_observable``."""
    groups: tuple = ("CBC",)
    """Analysis groups planned (Burst alerts have no distance)."""
    allow_mock: bool | None = None
    """Plan mock/test superevents (``MS``/``TS`` ids). None: ``piso alert`` plans them (you gave
    the notice), ``piso listen`` does not (GCN sends a mock alert about every hour)."""
    use_combined_skymap: bool = True
    """For an external (GRB) coincidence, plan on the combined GW + external map."""

    @classmethod
    def from_dict(cls, d, source="[criteria]"):
        known = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(d) - known)
        if unknown:
            raise PisoError(f"{source}: unknown criterion {unknown[0]!r}; known: {', '.join(sorted(known))}")
        c = cls()
        for key, value in d.items():
            name = f"{source} {key}"
            if key in ("significant", "allow_mock", "use_combined_skymap"):
                if not isinstance(value, bool):
                    raise PisoError(f"{name}: give true or false, not {value!r}")
            elif key == "max_far":
                value = _far(value, name)
            elif key in ("min_has_ns", "min_bns_nsbh", "min_observable"):
                value = _fraction(value, name)
            elif key == "max_distance":
                value = parse_quantity(value, u.Mpc, name=name)
            elif key == "max_area":
                value = parse_quantity(value, u.deg**2, name=name)
            elif key == "observable_within":
                value = parse_quantity(value, u.h, name=name)
            elif key == "groups":
                value = tuple(str(g) for g in (value if isinstance(value, list) else [value]))
            setattr(c, key, value)
        return c


@dataclass
class TelescopeSetup:
    """One telescope to plan for: a label and ``piso plan`` options."""

    label: str
    """Name of this setup's files (``vla-s.ecsv``...)."""
    options: dict
    """``piso plan`` long options without dashes (``band = "S"``, ``no_calibrators = true``)."""
    exports: tuple = ()
    """Telescope formats to export (``vla-opt``, ``meerkat-astrokat``, ...)."""

    @property
    def telescope(self):
        return str(self.options.get("telescope", "vla"))

    @classmethod
    def from_dict(cls, d, source="[[telescope]]"):
        d = {k.replace("-", "_"): v for k, v in d.items()}
        exports = d.pop("export", d.pop("exports", []))
        exports = (exports,) if isinstance(exports, str) else tuple(str(e) for e in exports)
        label = d.pop("name", None)
        if label is None:
            tel = Path(str(d.get("telescope", "vla"))).stem
            label = f"{tel}-{d['band']}" if "band" in d else tel
        label = re.sub(r"[^a-z0-9_.-]+", "-", str(label).lower())
        for key in ("output", "o", "skymap", "example", "force"):
            if key in d:
                raise PisoError(f"{source}: {key!r} is set by piso alert (one folder per notice), drop it")
        return cls(label=label, options=d, exports=exports)

    def argv(self):
        """The options as ``piso plan`` arguments."""
        out = []
        for key, value in self.options.items():
            flag = "--" + key.replace("_", "-")
            if value is True:
                out.append(flag)
            elif value is False:
                out.append("--no-" + key.replace("_", "-"))
            elif isinstance(value, list):
                out += [flag] + [str(v) for v in value]
            else:
                out += [flag, str(value)]
        return out


@dataclass
class KafkaSettings:
    """GCN Kafka connection; credentials default to the environment, never printed."""

    client_id: str | None = None
    """GCN client id (default ``$GCN_KAFKA_CLIENT_ID``)."""
    client_secret: str | None = field(default=None, repr=False)
    """GCN client secret (default ``$GCN_KAFKA_CLIENT_SECRET``)."""
    domain: str = "gcn.nasa.gov"
    """GCN domain (``test.gcn.nasa.gov`` for the test broker)."""
    topics: tuple = ("igwn.gwalert",)
    """Topics to subscribe to."""
    group_id: str | None = None
    """Kafka consumer group; a fixed one lets a restart resume where it stopped
    (default ``piso-`` + a hash of the client id)."""
    config: dict = field(default_factory=dict)
    """Further librdkafka settings."""

    def credentials(self):
        cid = self.client_id or os.environ.get("GCN_KAFKA_CLIENT_ID")
        secret = self.client_secret or os.environ.get("GCN_KAFKA_CLIENT_SECRET")
        if not cid or not secret:
            raise PisoError("piso listen needs GCN Kafka credentials: set [kafka] client_id and client_secret "
                            "in the config file or GCN_KAFKA_CLIENT_ID and GCN_KAFKA_CLIENT_SECRET "
                            "(from https://gcn.nasa.gov/quickstart)")
        return cid, secret


@dataclass
class AlertConfig:
    """The whole alert configuration."""

    out: Path = Path("alerts")
    """Folder for the plans: OUT/SUPEREVENT/NN-ALERTTYPE/."""
    catalog: str | None = None
    """Galaxy catalog (file or named store) for every telescope."""
    criteria: Criteria = field(default_factory=Criteria)
    telescopes: list = field(default_factory=list)
    kafka: KafkaSettings = field(default_factory=KafkaSettings)
    path: str | None = None
    """The file it was read from."""


EXAMPLE_CONFIG = """\
# piso alert / piso listen configuration (TOML).
# Any criterion left out is not applied; the first that fails is reported on one line.

[alerts]
out = "alerts"                  # plans go to OUT/SUPEREVENT/NN-ALERTTYPE/
catalog = "glade+"              # a catalog file or a store made by `piso catalog ingest`

[criteria]
significant = true              # LVK's significant flag
max_far = "1/yr"                # false-alarm rate
min_has_ns = 0.5                # properties.HasNS
min_bns_nsbh = 0.5              # classification BNS + NSBH
max_distance = "300Mpc"         # posterior mean distance (sky map DISTMEAN)
max_area = "1000deg2"           # 90 % credible area
min_observable = 0.2            # share of the 90 % region observable from a telescope ...
observable_within = "24h"       # ... within this time of planning; else that telescope is skipped
# allow_mock = true             # MS/TS mock events: default planned by piso alert, not by piso listen
use_combined_skymap = true      # GW + GRB combined map for an external coincidence

# One table per telescope: any `piso plan` long option (dashes or underscores),
# true/false for switches, a list for options taking several values.
[[telescope]]
telescope = "vla"
band = "S"
time = "2h"
export = ["vla-opt"]

[[telescope]]
telescope = "meerkat"
band = "L"
time = "2h"
export = ["meerkat-astrokat"]

[kafka]
# client_id = "..."             # or $GCN_KAFKA_CLIENT_ID
# client_secret = "..."         # or $GCN_KAFKA_CLIENT_SECRET (never printed)
domain = "gcn.nasa.gov"
topics = ["igwn.gwalert"]
# group_id = "piso-myobservatory"   # fixed group: a restart resumes where it stopped
"""
"""The example configuration written by ``piso alert --write-config``."""


def load_config(path) -> AlertConfig:
    """Read an alert configuration file.

    Raises
    ------
    PisoError
        Naming the file and the key at fault.
    """
    path = Path(path)
    try:
        d = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise PisoError(f"{path}: no such config file (piso alert --write-config {path} writes an example)") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise PisoError(f"{path}: not a valid TOML file: {exc}") from None
    unknown = sorted(set(d) - {"alerts", "criteria", "telescope", "kafka"})
    if unknown:
        raise PisoError(f"{path}: unknown section [{unknown[0]}]; known: [alerts], [criteria], [[telescope]], [kafka]")
    alerts = dict(d.get("alerts", {}))
    bad = sorted(set(alerts) - {"out", "catalog"})
    if bad:
        raise PisoError(f"{path}: [alerts] {bad[0]}: unknown key (known: out, catalog)")
    cfg = AlertConfig(path=str(path))
    if "out" in alerts:
        cfg.out = Path(alerts["out"]).expanduser()
        if not cfg.out.is_absolute():
            cfg.out = path.parent / cfg.out
    cfg.catalog = alerts.get("catalog")
    cfg.criteria = Criteria.from_dict(d.get("criteria", {}), source=f"{path}: [criteria]")
    tels = d.get("telescope", [])
    if isinstance(tels, dict):
        tels = [tels]
    cfg.telescopes = [TelescopeSetup.from_dict(t, source=f"{path}: [[telescope]] {i + 1}")
                      for i, t in enumerate(tels)]
    labels = [t.label for t in cfg.telescopes]
    if len(set(labels)) != len(labels):
        raise PisoError(f"{path}: two [[telescope]] tables have the same name; give each a distinct name = ...")
    k = dict(d.get("kafka", {}))
    known = set(KafkaSettings.__dataclass_fields__)
    bad = sorted(set(k) - known)
    if bad:
        raise PisoError(f"{path}: [kafka] {bad[0]}: unknown key (known: {', '.join(sorted(known))})")
    if "topics" in k:
        k["topics"] = tuple(k["topics"]) if isinstance(k["topics"], list) else (str(k["topics"]),)
    cfg.kafka = KafkaSettings(**k)
    return cfg


@dataclass
class Verdict:
    """The outcome of a check: passed, or the one line saying why not."""

    ok: bool
    reason: str = ""
    facts: dict = field(default_factory=dict)


def _fmt_rate(q):
    return f"{q.to_value(u.Hz):.3g} Hz (1 per {(1 / q).to_value(u.yr):.3g} yr)"


def check_notice(notice, criteria: Criteria, *, allow_mock=True) -> Verdict:
    """The criteria that need only the notice (not the sky map)."""
    ev = notice.event or {}
    mock = criteria.allow_mock if criteria.allow_mock is not None else allow_mock
    if notice.mock and not mock:
        return Verdict(False, f"{notice.superevent_id} is a mock/test event (allow_mock = false)")
    if criteria.groups and ev.get("group") not in criteria.groups:
        return Verdict(False, f"group {ev.get('group')!r} is not one of groups = {list(criteria.groups)}")
    if criteria.significant and not ev.get("significant"):
        return Verdict(False, "not significant (significant = true)")
    if criteria.max_far is not None and notice.far is not None and notice.far > criteria.max_far:
        return Verdict(False, f"FAR {_fmt_rate(notice.far)} > max_far {_fmt_rate(criteria.max_far)}")
    props, cls = ev.get("properties") or {}, ev.get("classification") or {}
    if criteria.min_has_ns is not None:
        has_ns = props.get("HasNS")
        if has_ns is None or has_ns < criteria.min_has_ns:
            return Verdict(False, f"HasNS {has_ns} < min_has_ns {criteria.min_has_ns}")
    if criteria.min_bns_nsbh is not None:
        p = cls.get("BNS", 0.0) + cls.get("NSBH", 0.0) if cls else None
        if p is None or p < criteria.min_bns_nsbh:
            return Verdict(False, f"BNS+NSBH {p if p is None else round(p, 4)} < min_bns_nsbh {criteria.min_bns_nsbh}")
    return Verdict(True)


def check_skymap(localization, criteria: Criteria) -> Verdict:
    """The criteria on the sky map: distance and 90 % area."""
    area = localization.area(0.9)
    dist = localization.meta.get("distmean")
    facts = {"area_90_deg2": float(area.to_value(u.deg**2)),
             "distmean_mpc": None if dist is None else float(dist)}
    if criteria.max_distance is not None:
        if dist is None or not np.isfinite(dist):
            return Verdict(False, "the sky map has no distance (max_distance is set)", facts)
        if dist * u.Mpc > criteria.max_distance:
            return Verdict(False, f"distance {dist:.0f} Mpc > max_distance {criteria.max_distance:.0f}", facts)
    if criteria.max_area is not None and area > criteria.max_area:
        return Verdict(False, f"90% area {area.to_value(u.deg**2):.0f} deg2 > max_area "
                              f"{criteria.max_area.to_value(u.deg**2):.0f} deg2", facts)
    return Verdict(True, "", facts)


def observable_fraction(localization, telescope, start, within, *, min_window=30 * u.min):
    """Share of the 90 % region's probability observable from ``telescope`` for at least
    ``min_window`` between ``start`` and ``start + within`` (cell centres of the map)."""
    import astropy_healpix as ah

    from ..visibility import observable_mask

    cells = np.flatnonzero(localization.credible_area_cells(0.9))
    level, ipix = ah.uniq_to_level_ipix(localization.uniq[cells])
    ra, dec = ah.healpix_to_lonlat(ipix, ah.level_to_nside(level), order="nested")
    prob = localization.probability()[cells]
    ok = observable_mask(telescope, ra.deg, dec.deg, start, start + within, min_duration=min_window)
    return float(prob[ok].sum() / prob.sum())
