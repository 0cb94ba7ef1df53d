"""IGWN alert notices: decode, validate against the published schema, extract the sky map.

The LIGO/Virgo/KAGRA notices that GCN distributes on the Kafka topic ``igwn.gwalert``
are JSON documents (also Avro container files on some brokers, and VOEvent XML on
the older channels) with the multi-order FITS sky map embedded in base64. JSON and
Avro notices are checked against the JSON schema of the ``igwn-gwalert-schema``
package (an Avro record is first turned into the same JSON document); a VOEvent is
read for the same fields, and its sky map is given by URL only.
"""

import base64
import binascii
import hashlib
import io
import json
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import astropy.units as u

from ..errors import PisoError

__all__ = ["Notice", "read_notice", "decode_notice", "ALERT_TYPES", "is_mock"]

ALERT_TYPES = ("EARLYWARNING", "PRELIMINARY", "INITIAL", "UPDATE", "RETRACTION")
"""Alert types of the IGWN schema, in the order they are issued."""

_AVRO_MAGIC = b"Obj\x01"
_FITS_MAGIC = b"SIMPLE  ="


def is_mock(superevent_id):
    """True for mock (``MS...``) and test (``TS...``) superevents, not real candidates."""
    return str(superevent_id)[:1] in ("M", "T")


@dataclass
class Notice:
    """One IGWN alert notice, decoded and validated."""

    superevent_id: str
    """GraceDB superevent id, e.g. ``S230518h`` (``MS...`` for mock events)."""
    alert_type: str
    """One of :data:`ALERT_TYPES`."""
    time_created: str
    """When the notice was made (ISO 8601, UTC)."""
    event: dict | None
    """The ``event`` block (None for a retraction), without the sky map."""
    external_coinc: dict | None
    """The ``external_coinc`` block (GRB coincidence), without its combined sky map."""
    urls: dict
    """URLs of the event (``gracedb``)."""
    skymap: bytes | None = None
    """The embedded multi-order FITS sky map, decoded; None if there is none."""
    combined_skymap: bytes | None = None
    """The GW + external combined sky map of an external coincidence, if any."""
    skymap_url: str | None = None
    """The sky map's URL (VOEvent notices carry the map by URL only)."""
    skymap_problem: str | None = None
    """Why a sky map the notice carries cannot be used (e.g. not base64), or None."""
    source: str = "<notice>"
    """Where the notice came from (file name, ``<stdin>``, Kafka topic and offset)."""
    format: str = "json"
    """``json``, ``avro`` or ``voevent``."""
    key: str = ""
    """Content hash identifying this notice (the same notice in JSON or Avro has the same key)."""
    extra: dict = field(default_factory=dict)
    """Anything else read from the notice."""

    @property
    def far(self) -> u.Quantity | None:
        """False-alarm rate (Hz), or None."""
        if not self.event or self.event.get("far") is None:
            return None
        return float(self.event["far"]) * u.Hz

    @property
    def event_time(self):
        """Merger time (`~astropy.time.Time`), or None."""
        from astropy.time import Time

        if not self.event or not self.event.get("time"):
            return None
        return Time(self.event["time"].rstrip("Z"), format="isot", scale="utc")

    @property
    def mock(self) -> bool:
        """True for a mock or test superevent (``MS``/``TS`` ids)."""
        return is_mock(self.superevent_id)

    def summary(self) -> dict:
        """A JSON-ready record of the notice without the sky map bytes."""
        out = {"superevent_id": self.superevent_id, "alert_type": self.alert_type,
               "time_created": self.time_created, "event": self.event,
               "external_coinc": self.external_coinc, "urls": self.urls, "format": self.format,
               "source": self.source, "key": self.key}
        if self.skymap_url:
            out["skymap_url"] = self.skymap_url
        if self.skymap_problem:
            out["skymap_problem"] = self.skymap_problem
        return out


@lru_cache(maxsize=1)
def _schema():
    from importlib import resources

    try:
        text = (resources.files("igwn_gwalert_schema") / "igwn.alerts.Alert.schema.json").read_text()
    except ModuleNotFoundError:
        raise PisoError("validating IGWN notices needs the igwn-gwalert-schema package "
                        "(pip install igwn-gwalert-schema)") from None
    return json.loads(text)


def _validator():
    import jsonschema

    schema = _schema()
    cls = jsonschema.validators.validator_for(schema)
    return cls(schema)


def _short(text, n=160):
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[: n - 3] + "..."


def validate_document(doc, source):
    """Check a JSON notice against the IGWN schema; one-line `PisoError` naming the field if not."""
    import jsonschema

    error = jsonschema.exceptions.best_match(_validator().iter_errors(doc))
    if error is not None:
        where = ".".join(str(p) for p in error.absolute_path) or "top level"
        # oneOf failures quote the (possibly megabyte) value: name the field, not the value
        message = error.message if len(error.message) < 300 else f"{type(error.instance).__name__} value is not allowed"
        raise PisoError(f"{source}: not a valid IGWN alert notice: {where}: {_short(message)}")
    from astropy.time import Time

    for where, value in (("time_created", doc.get("time_created")),
                         ("event.time", (doc.get("event") or {}).get("time"))):
        if value is None:
            continue
        try:
            Time(str(value).rstrip("Z"), format="isot", scale="utc")
        except ValueError:
            raise PisoError(f"{source}: not a valid IGWN alert notice: {where}: {_short(repr(value))} "
                            "is not an ISO 8601 time") from None


def _decode_map(text, what):
    """(bytes, None) or (None, reason) for a base64 sky map string."""
    if text is None:
        return None, None
    try:
        data = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        return None, f"{what} is not valid base64 (elided or truncated?)"
    if not data.startswith(_FITS_MAGIC):
        return None, f"{what} is not a FITS file"
    return data, None


def _key(doc):
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _from_document(doc, source, fmt):
    validate_document(doc, source)
    event = dict(doc["event"]) if doc.get("event") else None
    ext = dict(doc["external_coinc"]) if doc.get("external_coinc") else None
    skymap = combined = problem = None
    if event is not None:
        skymap, problem = _decode_map(event.pop("skymap", None), "event.skymap")
    if ext is not None:
        combined, p2 = _decode_map(ext.pop("combined_skymap", None), "external_coinc.combined_skymap")
        problem = problem or (p2 if skymap is None else None)
    return Notice(superevent_id=doc["superevent_id"], alert_type=doc["alert_type"],
                  time_created=doc["time_created"], event=event, external_coinc=ext,
                  urls=dict(doc.get("urls") or {}), skymap=skymap, combined_skymap=combined,
                  skymap_problem=problem, source=source, format=fmt, key=_key(doc))


def _avro_document(data, source):
    try:
        import fastavro
    except ModuleNotFoundError:
        raise PisoError(f"{source}: reading Avro notices needs fastavro (pip install fastavro)") from None
    try:
        records = list(fastavro.reader(io.BytesIO(data)))
    except Exception as exc:  # fastavro raises many types for a damaged container
        raise PisoError(f"{source}: not a valid Avro notice: {_short(exc)}") from None
    if len(records) != 1:
        raise PisoError(f"{source}: an Avro notice holds one record, this file has {len(records)}")
    doc = records[0]
    # the JSON form of the same notice: bytes in base64
    for block, name in (("event", "skymap"), ("external_coinc", "combined_skymap")):
        if isinstance(doc.get(block), dict) and isinstance(doc[block].get(name), bytes):
            doc[block][name] = base64.b64encode(doc[block][name]).decode()
    return doc


def _voevent(data, source):
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise PisoError(f"{source}: not a valid VOEvent XML notice: {exc}") from None
    params = {p.get("name"): p.get("value") for p in root.iter("Param")}
    if "GraceID" not in params or "AlertType" not in params:
        raise PisoError(f"{source}: not an IGWN VOEvent (no GraceID/AlertType parameters)")
    alert_type = params["AlertType"].upper().replace("_", "").replace(" ", "")
    if alert_type not in ALERT_TYPES:
        raise PisoError(f"{source}: VOEvent AlertType {params['AlertType']!r} is not one of {', '.join(ALERT_TYPES)}")
    date = root.findtext("Who/Date") or ""
    event = None
    if alert_type != "RETRACTION":
        try:
            groups = {g.get("name"): {p.get("name"): float(p.get("value")) for p in g.iter("Param")}
                      for g in root.iter("Group") if g.get("name") in ("Classification", "Properties")}
        except (TypeError, ValueError):
            raise PisoError(f"{source}: VOEvent Classification/Properties hold a value that is not a number") from None
        iso = root.findtext(".//ISOTime")
        try:
            far = float(params.get("FAR"))
        except (TypeError, ValueError):
            raise PisoError(f"{source}: VOEvent FAR {params.get('FAR')!r} is not a number") from None
        event = {"time": iso, "far": far, "significant": params.get("Significant") == "1",
                 "instruments": [s for s in (params.get("Instruments") or "").split(",") if s],
                 "group": params.get("Group"), "pipeline": params.get("Pipeline"),
                 "search": params.get("Search"), "classification": groups.get("Classification", {}),
                 "properties": groups.get("Properties", {})}
    url = params.get("skymap_fits")
    return Notice(superevent_id=params["GraceID"], alert_type=alert_type, time_created=date, event=event,
                  external_coinc=None, urls={"gracedb": params.get("EventPage", "")}, skymap_url=url,
                  source=source, format="voevent",
                  key=hashlib.sha256(data).hexdigest()[:16],
                  extra={"ivorn": root.get("ivorn"), "role": root.get("role")})


def decode_notice(data, source="<notice>") -> Notice:
    """Decode and validate one notice from its bytes (JSON, Avro container or VOEvent XML).

    Raises
    ------
    PisoError
        One line naming the source and the field at fault if the notice is malformed.
    """
    if data is None:
        raise PisoError(f"{source}: empty notice")
    if isinstance(data, str):
        data = data.encode()
    head = bytes(data[:64]).lstrip()
    if bytes(data[:4]) == _AVRO_MAGIC:
        return _from_document(_avro_document(bytes(data), source), source, "avro")
    if head.startswith(b"<"):
        return _voevent(bytes(data), source)
    if not head:
        raise PisoError(f"{source}: empty notice")
    try:
        doc = json.loads(bytes(data))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise PisoError(f"{source}: not a JSON, Avro or VOEvent notice: {_short(exc)}") from None
    if not isinstance(doc, dict):
        raise PisoError(f"{source}: not a valid IGWN alert notice: top level: a JSON object is needed")
    return _from_document(doc, source, "json")


def read_notice(path) -> Notice:
    """Read one notice from a file, or from standard input for ``-``."""
    import sys

    if str(path) == "-":
        return decode_notice(sys.stdin.buffer.read(), "<stdin>")
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise PisoError(f"{path}: no such notice file") from None
    except IsADirectoryError:
        raise PisoError(f"{path}: is a folder, not a notice file") from None
    return decode_notice(data, str(path))
