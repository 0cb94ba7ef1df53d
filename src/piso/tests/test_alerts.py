"""piso alert / piso listen on the real LVK example notices of MS181101ab (../shared/reference/alerts)."""

import base64
import json
import os
from pathlib import Path

import numpy as np
import pytest

from piso.alerts.criteria import EXAMPLE_CONFIG, AlertConfig, Criteria, TelescopeSetup, load_config
from piso.alerts.handle import handle_notice
from piso.alerts.listen import listen
from piso.alerts.notice import decode_notice, read_notice
from piso.cli import main
from piso.errors import PisoError

from .conftest import shared_data_dir

NOTICES = ["earlywarning", "preliminary", "initial", "update", "ext-update", "retraction"]
PLAN = ["--time", "20min", "--no-calibrators", "-q"]


@pytest.fixture(scope="module")
def alerts_dir():
    path = shared_data_dir().parent / "reference" / "alerts"
    if not path.is_dir():
        pytest.skip(f"reference notices not found at {path}")
    return path


def _notice_path(alerts_dir, name):
    return alerts_dir / (f"MS181101ab-{name}.json" if not name.endswith((".avro", ".xml", ".json")) else name)


@pytest.fixture(scope="module")
def catalog(alerts_dir, tmp_path_factory):
    """120 synthetic galaxies in the 90 % volume of MS181101ab (the 50MGC strip misses it)."""
    from piso.catalogs.synthetic import uniform_in_volume
    from piso.localization import Localization

    doc = json.loads(_notice_path(alerts_dir, "preliminary").read_bytes())
    folder = tmp_path_factory.mktemp("alertcat")
    (folder / "map.fits").write_bytes(base64.b64decode(doc["event"]["skymap"]))
    cat = uniform_in_volume(Localization.read(folder / "map.fits"), 120, seed=3)
    path = folder / "galaxies.ecsv"
    cat.to_table().write(path)
    return path


def _config(out, catalog, **criteria):
    cfg = AlertConfig(out=Path(out), catalog=str(catalog), criteria=Criteria(**criteria))
    cfg.telescopes = [TelescopeSetup.from_dict({"telescope": "vla", "band": "S", "time": "20min",
                                                "no_calibrators": True, "quiet": True, "export": ["vla-opt"]})]
    return cfg


# ------------------------------------------------------------------ decoding and validation

def test_every_reference_notice_decodes(alerts_dir):
    from ligo.skymap.io import read_sky_map

    files = sorted(p for p in alerts_dir.iterdir() if p.suffix in (".json", ".avro", ".xml"))
    assert len(files) == 10
    for path in files:
        n = read_notice(path)
        assert n.superevent_id == "MS181101ab" and n.mock
        assert (n.event is None) == (n.alert_type == "RETRACTION")
    js, av = read_notice(_notice_path(alerts_dir, "preliminary")), read_notice(alerts_dir / "MS181101ab-preliminary.avro")
    assert av.format == "avro" and js.key == av.key and js.skymap == av.skymap
    # the decoded map is the base64 of the file, a FITS multi-order map naming the event
    doc = json.loads(_notice_path(alerts_dir, "preliminary").read_bytes())
    assert js.skymap == base64.b64decode(doc["event"]["skymap"])
    ext = read_notice(_notice_path(alerts_dir, "ext-update"))
    assert ext.combined_skymap is not None and ext.combined_skymap != ext.skymap
    assert ext.external_coinc["observatory"] == "Fermi"
    xml = read_notice(alerts_dir / "MS181101ab-2-Preliminary.xml")
    assert xml.format == "voevent" and xml.skymap_url.endswith("bayestar.multiorder.fits,0")
    assert xml.event["far"] == pytest.approx(js.event["far"]) and xml.event["classification"] == js.event["classification"]
    assert read_notice(alerts_dir / "MS181101ab-5-Retraction.xml").alert_type == "RETRACTION"
    short = read_notice(alerts_dir / "MS181101ab-preliminary_displayexample.json")
    assert short.skymap is None and "base64" in short.skymap_problem
    m = read_sky_map(__import__("io").BytesIO(js.skymap), moc=True)
    assert m.meta["objid"] == "MS181101ab"


def _mutations(doc):
    """Corrupted copies of a real notice: (name, document or bytes, field named in the error)."""
    def m(f):
        d = json.loads(json.dumps(doc))
        f(d)
        return d

    return [
        ("no-id", m(lambda d: d.pop("superevent_id")), "superevent_id"),
        ("far-text", m(lambda d: d["event"].__setitem__("far", "small")), "event"),
        ("bad-type", m(lambda d: d.__setitem__("alert_type", "PRELIM")), "alert_type"),
        ("skymap-number", m(lambda d: d["event"].__setitem__("skymap", 42)), "event"),
        ("bad-time", m(lambda d: d.__setitem__("time_created", "yesterday")), "time_created"),
        ("not-object", [1, 2], "top level"),
        ("truncated", json.dumps(doc)[:5000].encode(), "not a JSON"),
    ]


def test_corrupted_notices_are_rejected_on_one_line(alerts_dir, tmp_path, capsys):
    doc = json.loads(_notice_path(alerts_dir, "preliminary").read_bytes())
    for name, bad, field in _mutations(doc):
        path = tmp_path / f"{name}.json"
        path.write_bytes(bad if isinstance(bad, bytes) else json.dumps(bad).encode())
        with pytest.raises(PisoError) as err:
            read_notice(path)
        msg = str(err.value)
        assert str(path) in msg and field in msg and "\n" not in msg and len(msg) < 400, msg
        assert main(["alert", str(path), "-o", str(tmp_path / "out")]) == 2
        e = capsys.readouterr().err.strip().splitlines()
        assert len(e) == 1 and e[0].startswith(f"piso: error: {path}: ") and field in e[0], e
    assert not (tmp_path / "out").exists()  # nothing planned, no folder made
    avro = (alerts_dir / "MS181101ab-preliminary.avro").read_bytes()
    with pytest.raises(PisoError, match="Avro"):
        decode_notice(avro[: len(avro) // 2], "half.avro")
    xml = (alerts_dir / "MS181101ab-2-Preliminary.xml").read_text()
    for bad, word in [(xml[:3000], "not a valid VOEvent"), (xml.replace('"9.11069936486e-14"', '"?"'), "FAR"),
                      (xml.replace('value="Preliminary"', 'value="Soon"'), "AlertType"),
                      (xml.replace('value="0.95"', 'value="high"'), "not a number")]:
        with pytest.raises(PisoError, match=word):
            decode_notice(bad, "bad.xml")


# ------------------------------------------------------------------ piso alert

def test_alert_plans_every_notice_and_retraction_plans_nothing(alerts_dir, catalog, tmp_path, capsys):
    from piso.plan import Plan

    out = tmp_path / "alerts"
    base = ["--catalog", str(catalog), "--telescope", "vla", "--band", "S", "--export", "vla-opt",
            "-o", str(out), *PLAN]
    seen = {}
    for i, name in enumerate(NOTICES, 1):
        assert main(["alert", str(_notice_path(alerts_dir, name)), *base]) == 0
        last = capsys.readouterr().out.strip().splitlines()[-1]
        ntype = read_notice(_notice_path(alerts_dir, name)).alert_type
        folder = out / "MS181101ab" / f"{i:02d}-{ntype}"
        assert folder.is_dir() and last.startswith(f"MS181101ab/{folder.name}: ")
        assert (folder / "result.txt").read_text().strip() == last
        if name == "retraction":
            assert "retracted" in last and not list(folder.glob("*.ecsv"))
            continue
        plan = Plan.read(folder / "vla-S.ecsv".lower())
        assert (folder / "vla-s.vla-opt.txt").is_file() and plan.summary["event"] == "MS181101ab"
        assert plan.pointings and plan.summary["time_used_s"] <= 20 * 60
        # the map planned on is the notice's (the combined GW+GRB one for the external coincidence)
        doc = json.loads(_notice_path(alerts_dir, name).read_bytes())
        want = doc["external_coinc"]["combined_skymap"] if doc["external_coinc"] else doc["event"]["skymap"]
        assert (folder / "skymap.multiorder.fits").read_bytes() == base64.b64decode(want)
        seen[folder] = (folder / "vla-s.ecsv").read_bytes()
        # an UPDATE is planned again (the block starts later); an unchanged map is pointed out
        assert ("the same map as" in last) == (name not in ("earlywarning", "ext-update"))  # all one map here
    state = json.loads((out / "MS181101ab" / "state.json").read_text())
    assert state["retracted"] and [n["alert_type"] for n in state["notices"]][-1] == "RETRACTION"
    assert [n["status"] for n in state["notices"]] == ["planned"] * 5 + ["retracted"]
    # the same notice again: not planned twice; a notice after the retraction: skipped, plans kept
    assert main(["alert", str(_notice_path(alerts_dir, "preliminary")), *base]) == 0
    assert "already handled" in capsys.readouterr().out
    assert main(["alert", str(_notice_path(alerts_dir, "update")), "--again", *base]) == 0
    assert "was retracted" in capsys.readouterr().out.strip().splitlines()[-1]
    assert len(list((out / "MS181101ab").glob("[0-9]*"))) == 7
    for folder, text in seen.items():
        assert (folder / "vla-s.ecsv").read_bytes() == text


def test_early_warning_without_a_map_is_skipped_with_the_reason(alerts_dir, catalog, tmp_path, capsys):
    doc = json.loads(_notice_path(alerts_dir, "earlywarning").read_bytes())
    doc["event"]["skymap"] = None
    path = tmp_path / "ew-nomap.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "out"
    args = ["--catalog", str(catalog), "-o", str(out), *PLAN]
    assert main(["alert", str(path), *args]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("MS181101ab/01-EARLYWARNING: skipped: no usable sky map") and "\n" not in line
    assert not list((out / "MS181101ab" / "01-EARLYWARNING").glob("*.ecsv"))
    assert main(["alert", str(alerts_dir / "MS181101ab-preliminary_displayexample.json"), *args]) == 0
    assert "not valid base64" in capsys.readouterr().out
    # a FITS file that is not a sky map: an error on one line, recorded, and tried again next time
    doc = json.loads(_notice_path(alerts_dir, "initial").read_bytes())
    doc["event"]["skymap"] = base64.b64encode(b"SIMPLE  =" + b" " * 2871).decode()
    path.write_text(json.dumps(doc))
    assert main(["alert", str(path), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("piso: error: MS181101ab/03-INITIAL: error: ")
    assert "skymap.multiorder.fits" in err[0]
    assert main(["alert", str(path), *args]) == 2
    assert (out / "MS181101ab" / "04-INITIAL" / "result.txt").is_file()


def test_avro_notice_from_standard_input_plans(alerts_dir, catalog, tmp_path, monkeypatch, capsys):
    import io
    import sys

    data = (alerts_dir / "MS181101ab-preliminary.avro").read_bytes()
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))
    assert main(["alert", "-", "--catalog", str(catalog), "-o", str(tmp_path), *PLAN]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith("MS181101ab/01-PRELIMINARY: planned:")
    folder = tmp_path / "MS181101ab" / "01-PRELIMINARY"
    doc = json.loads((folder / "notice.json").read_text())
    assert (doc["source"], doc["format"]) == ("<stdin>", "avro") and (folder / "vla.ecsv").is_file()


def test_criteria_each_fail_on_one_line(alerts_dir, catalog, tmp_path):
    import astropy_healpix as ah
    from ligo.skymap.io import read_sky_map

    notice = read_notice(_notice_path(alerts_dir, "preliminary"))
    (tmp_path / "m.fits").write_bytes(notice.skymap)
    sky = read_sky_map(str(tmp_path / "m.fits"), moc=True)
    # 90 % area straight from the UNIQ cells, independent of piso.localization
    level, _ = ah.uniq_to_level_ipix(sky["UNIQ"])
    cell_sr = ah.nside_to_pixel_area(ah.level_to_nside(level)).to_value("sr")
    order = np.argsort(-sky["PROBDENSITY"])
    cum = np.cumsum((sky["PROBDENSITY"] * cell_sr)[order])
    area90 = np.degrees(1) ** 2 * cell_sr[order][: np.searchsorted(cum, 0.9) + 1].sum()
    dist = sky.meta["distmean"]
    cases = [
        (dict(max_far="1e-14 Hz"), "max_far"),
        (dict(min_has_ns=0.99), "HasNS"),
        (dict(min_bns_nsbh=0.97), "BNS+NSBH"),  # 0.95 + 0.01
        (dict(max_distance=f"{dist * 0.9}Mpc"), "max_distance"),
        (dict(max_area=f"{area90 * 0.9}deg2"), "max_area"),
        (dict(allow_mock=False), "mock"),
        (dict(groups=["Burst"]), "group"),
        (dict(min_observable=1.0, observable_within="1min"), "min_observable"),
    ]
    for i, (crit, word) in enumerate(cases):
        cfg = _config(tmp_path / f"o{i}", catalog)
        cfg.criteria = Criteria.from_dict(crit)
        outcome = handle_notice(notice, cfg)
        assert outcome.status == "skipped" and word in outcome.line and not outcome.plans, (crit, outcome.line)
        assert (outcome.folder / "result.txt").read_text().count("\n") == 1
    # just inside the limits: planned (and the area is the one ligo.skymap finds)
    cfg = _config(tmp_path / "pass", catalog)
    cfg.criteria = Criteria.from_dict(dict(significant=True, max_far="1/yr", min_has_ns=0.9, min_bns_nsbh=0.95,
                                           max_distance=f"{dist * 1.1}Mpc", max_area=f"{area90 * 1.1}deg2",
                                           min_observable=0.9, observable_within="24h"))
    outcome = handle_notice(notice, cfg, stream=open(os.devnull, "w"))
    assert outcome.status == "planned", outcome.line
    from piso.localization import Localization

    assert Localization.read(tmp_path / "m.fits").area(0.9).to_value("deg2") == pytest.approx(area90, rel=0.02)


def test_observable_fraction_agrees_with_astropy_altaz(alerts_dir, tmp_path):
    import astropy.units as u
    from astropy.coordinates import AltAz, SkyCoord
    from astropy.time import Time

    from piso.alerts.criteria import observable_fraction
    from piso.localization import Localization
    from piso.telescopes import get_telescope

    (tmp_path / "m.fits").write_bytes(read_notice(_notice_path(alerts_dir, "preliminary")).skymap)
    loc = Localization.read(tmp_path / "m.fits")
    start = Time("2026-03-20T00:00:00")
    # MS181101ab is at dec -18: it transits at ~38 deg from the VLA, never rises at a site at +80
    vla = get_telescope("vla")
    frac = observable_fraction(loc, vla, start, 24 * u.h)
    times = start + np.linspace(0, 24, 97) * u.h
    c = SkyCoord(194.3 * u.deg, -17.9 * u.deg)
    alt = c.transform_to(AltAz(obstime=times, location=vla.location)).alt.deg
    assert (alt > 20).sum() * 0.25 > 1  # well up for hours: the whole region is observable
    assert frac > 0.95
    import dataclasses

    from astropy.coordinates import EarthLocation

    arctic = dataclasses.replace(vla, location=EarthLocation(lon=0 * u.deg, lat=80 * u.deg, height=0 * u.m))
    alt = c.transform_to(AltAz(obstime=times, location=arctic.location)).alt.deg
    assert alt.max() < 0  # never rises there
    assert observable_fraction(loc, arctic, start, 24 * u.h) == 0


# ------------------------------------------------------------------ config file

def test_example_config_is_valid_and_bad_keys_are_named(alerts_dir, catalog, tmp_path, capsys):
    path = tmp_path / "piso.toml"
    assert main(["alert", "--write-config", str(path)]) == 0
    assert path.read_text() == EXAMPLE_CONFIG
    assert main(["alert", "--write-config", str(path)]) == 2  # never overwritten
    capsys.readouterr()
    cfg = load_config(path)
    assert [t.label for t in cfg.telescopes] == ["vla-s", "meerkat-l"]
    assert cfg.criteria.max_far.to_value("Hz") == pytest.approx(1 / 3.15576e7)
    assert cfg.out == tmp_path / "alerts"
    from piso.alerts.handle import check_setups

    check_setups(cfg)
    bad = tmp_path / "bad.toml"
    for text, word in [("[criteria]\nmax_farr = '1/yr'\n", "max_farr"),
                       ("[criteria]\nmin_has_ns = 2\n", "min_has_ns"),
                       ("[[telescope]]\ntelescope = 'vla'\nbandd = 'S'\n", "bandd"),
                       ("[alerts\n", "TOML")]:
        bad.write_text(text + f"\n[alerts]\ncatalog = '{catalog}'\n" if word != "TOML" else text)
        rc = main(["alert", str(_notice_path(alerts_dir, "retraction")), "--config", str(bad)])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and word in err[0], err


# ------------------------------------------------------------------ piso listen

class _Message:
    def __init__(self, value, offset, error=None, topic="igwn.gwalert"):
        self._value, self._offset, self._error, self._topic = value, offset, error, topic

    def value(self):
        return self._value

    def error(self):
        return self._error

    def topic(self):
        return self._topic

    def offset(self):
        return self._offset


class _Consumer:
    """gcn-kafka's consume() interface over recorded messages."""

    def __init__(self, values):
        self.queue = [v if isinstance(v, _Message) else _Message(v, i) for i, v in enumerate(values)]
        self.stored = []

    def consume(self, num_messages=1, timeout=-1):
        batch, self.queue = self.queue[:num_messages], self.queue[num_messages:]
        return batch

    def store_offsets(self, message):
        self.stored.append(message.offset())


def test_listener_survives_bad_messages_and_resumes_without_replanning(alerts_dir, catalog, tmp_path):
    import io

    raw = {n: _notice_path(alerts_dir, n).read_bytes() for n in ("preliminary", "update", "retraction")}
    values = [raw["preliminary"], b"{corrupt", _Message(None, 2, error="broker: transport failure"),
              (alerts_dir / "MS181101ab-preliminary.avro").read_bytes(),  # the same notice in Avro
              raw["preliminary"].replace(b'"superevent_id"', b'"superevent"'),  # fails the schema
              raw["update"], raw["retraction"]]
    cfg = _config(tmp_path / "out", catalog, allow_mock=True)
    log = io.StringIO()
    consumer = _Consumer(values)
    counts = listen(consumer, cfg, out=log, batch=3, timeout=0, idle_stop=1, stream=io.StringIO())
    assert counts == {"planned": 2, "error": 3, "duplicate": 1, "retracted": 1}, log.getvalue()
    lines = log.getvalue().splitlines()
    assert len(lines) == 7 and sum(ln.startswith("piso: error:") for ln in lines) == 2
    assert "superevent_id" in lines[4]
    event = tmp_path / "out" / "MS181101ab"
    assert sorted(p.name for p in event.glob("[0-9]*")) == ["01-PRELIMINARY", "02-UPDATE", "03-RETRACTION"]
    assert consumer.stored == [0, 1, 3, 4, 5, 6]
    # a restart that is sent everything again plans nothing again
    again = listen(_Consumer(values), cfg, out=io.StringIO(), timeout=0, idle_stop=1, stream=io.StringIO())
    assert again == {"duplicate": 4, "error": 3}
    assert len(list(event.glob("[0-9]*"))) == 3
    # mock events are skipped by default in the listener
    cfg2 = _config(tmp_path / "out2", catalog)
    c = listen(_Consumer([raw["preliminary"]]), cfg2, out=log, timeout=0, idle_stop=1)
    assert c == {"skipped": 1} and "mock" in log.getvalue().splitlines()[-1]


def test_listen_needs_credentials_and_never_prints_them(catalog, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("GCN_KAFKA_CLIENT_ID", raising=False)
    monkeypatch.delenv("GCN_KAFKA_CLIENT_SECRET", raising=False)
    path = tmp_path / "piso.toml"
    path.write_text(f"[alerts]\ncatalog = '{catalog}'\n[[telescope]]\ntelescope = 'vla'\n")
    assert main(["listen", "--config", str(path)]) == 2
    assert "GCN_KAFKA_CLIENT_ID" in capsys.readouterr().err
    from piso.alerts.criteria import KafkaSettings

    assert "s3cret" not in repr(KafkaSettings(client_id="me", client_secret="s3cret"))


# ------------------------------------------------------------------ maps by URL and superevent id

@pytest.fixture
def map_server(skymaps):
    """A loopback HTTP server (127.0.0.1, a thread) serving a shared sky map; counts requests."""
    import http.server
    import threading

    data = (skymaps / "MS181101ab_bayestar.multiorder.fits").read_bytes()
    hits = []

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            hits.append(self.path)
            body, code = {"/maps/bayestar.multiorder.fits": (data, 200),
                          "/maps/page.html": (b"<html>sign in</html>", 200)}.get(self.path, (b"no", 404))
            self.send_response(code)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/maps/", data, hits
    server.shutdown()
    server.server_close()


def test_download_cache_from_a_loopback_server(map_server, tmp_path):
    from piso.alerts.fetch import resolve_skymap

    base, data, hits = map_server
    url = base + "bayestar.multiorder.fits"
    first = resolve_skymap(url, cache=tmp_path)
    assert Path(first).read_bytes() == data and Path(first).is_relative_to(tmp_path / "skymaps")
    assert resolve_skymap(url, cache=tmp_path) == first and len(hits) == 1  # second time: the cache
    with pytest.raises(PisoError, match="HTTP 404"):
        resolve_skymap(base + "gone.fits", cache=tmp_path)
    with pytest.raises(PisoError, match="not a FITS"):
        resolve_skymap(base + "page.html", cache=tmp_path)
    assert len(list((tmp_path / "skymaps").iterdir())) == 1  # failures are not cached
    with pytest.raises(PisoError, match="download failed"):
        resolve_skymap("http://127.0.0.1:9/x.fits", cache=tmp_path)  # discard port: refused
    assert resolve_skymap("local.fits") == "local.fits"


def test_plan_takes_a_url_and_a_superevent_id(map_server, catalog, tmp_path, monkeypatch, capsys):
    from piso.alerts import fetch
    from piso.plan import Plan

    base, data, hits = map_server
    monkeypatch.setenv("PISO_CACHE_DIR", str(tmp_path / "cache"))
    url = base + "bayestar.multiorder.fits"
    args = ["--catalog", str(catalog), "--time", "20min", "--no-calibrators", "-q"]
    assert main(["plan", url, *args, "-o", str(tmp_path / "a.ecsv")]) == 0
    assert Plan.read(tmp_path / "a.ecsv").summary["event"] == "MS181101ab"
    assert len(list((tmp_path / "cache" / "skymaps").iterdir())) == 1
    asked = []
    monkeypatch.setattr(fetch, "superevent_skymap_url", lambda sid, **kw: asked.append(sid) or url)
    assert main(["plan", "S230518h", *args, "-o", str(tmp_path / "b.ecsv")]) == 0
    assert asked == ["S230518h"] and len(hits) == 1  # resolved through the id, served from the cache
    assert Plan.read(tmp_path / "b.ecsv").summary["probability"] == Plan.read(tmp_path / "a.ecsv").summary["probability"]


def test_voevent_notice_plans_on_its_map_url(map_server, alerts_dir, catalog, tmp_path, monkeypatch, capsys):
    base, data, hits = map_server
    monkeypatch.setenv("PISO_CACHE_DIR", str(tmp_path / "cache"))
    xml = (alerts_dir / "MS181101ab-2-Preliminary.xml").read_text()
    xml = xml.replace("https://emfollow.docs.ligo.org/userguide/_static/", base).replace(",0\"", "\"")
    (tmp_path / "p.xml").write_text(xml)
    out = tmp_path / "out"
    assert main(["alert", str(tmp_path / "p.xml"), "--catalog", str(catalog), "-o", str(out), *PLAN]) == 0
    assert "planned: the sky map at " + base in capsys.readouterr().out
    assert (out / "MS181101ab" / "01-PRELIMINARY" / "skymap.multiorder.fits").read_bytes() == data
    assert main(["alert", str(alerts_dir / "MS181101ab-5-Retraction.xml"), "-o", str(out), "--catalog", str(catalog)]) == 0
    assert json.loads((out / "MS181101ab" / "state.json").read_text())["retracted"]


def test_gracedb_lookup_builds_the_public_api_urls(monkeypatch):
    """The real ligo-gracedb client, with its HTTP adapter replaced (no network)."""
    requests = pytest.importorskip("requests")
    GraceDb = pytest.importorskip("ligo.gracedb.rest").GraceDb

    from piso.alerts.fetch import is_superevent_id, superevent_skymap_url

    api = "https://gracedb.ligo.org/api/"
    root = {"templates": {"superevent-log-list-template": api + "superevents/{superevent_id}/logs/",
                          "superevent-file-detail-template": api + "superevents/{superevent_id}/files/{file_name}"}}
    logs = {"log": [{"N": 3, "filename": "bayestar.multiorder.fits", "file_version": 0},
                    {"N": 9, "filename": "Bilby.multiorder.fits", "file_version": 1},
                    {"N": 12, "filename": "Bilby.multiorder.png", "file_version": 0},
                    {"N": 7, "filename": "bayestar.multiorder.fits", "file_version": 1}]}
    answers = {api: root, api + "superevents/S230518h/logs/": logs}
    urls = []

    class Adapter(requests.adapters.BaseAdapter):
        def send(self, request, **kwargs):
            urls.append(request.url)
            r = requests.models.Response()
            r.status_code, r.url, r.request = (200 if request.url in answers else 404), request.url, request
            r._content = json.dumps(answers.get(request.url, {})).encode()
            r.headers["Content-Type"] = "application/json"
            return r

        def close(self):
            pass

    client = GraceDb(service_url=api, force_noauth=True)
    client.mount("https://", Adapter())
    url = superevent_skymap_url("S230518h", client=client)
    assert urls == [api, api + "superevents/S230518h/logs/"]
    assert url == api + "superevents/S230518h/files/Bilby.multiorder.fits,1"  # newest map in the log
    with pytest.raises(PisoError, match="S230519x: GraceDB look-up failed"):
        superevent_skymap_url("S230519x", client=client)
    assert is_superevent_id("S230518h") and is_superevent_id("MS181101ab") and not is_superevent_id("map.fits")
    assert not is_superevent_id("G123456")


def test_kafka_consumer_is_lazy_and_configured_for_resuming(monkeypatch):
    import subprocess
    import sys
    import types

    code = ("import sys, piso.cli, piso.alerts.listen, piso.alerts.fetch; "
            "print(sorted(m for m in ('gcn_kafka', 'confluent_kafka', 'ligo.gracedb.rest') if m in sys.modules))")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          check=True).stdout.strip() == "[]"
    made = {}

    class Consumer:
        def __init__(self, config=None, client_id=None, client_secret=None, domain=None):
            made.update(config=config, client_id=client_id, secret=client_secret, domain=domain)

        def subscribe(self, topics):
            made["topics"] = topics

    monkeypatch.setitem(sys.modules, "gcn_kafka", types.SimpleNamespace(Consumer=Consumer))
    monkeypatch.setenv("GCN_KAFKA_CLIENT_ID", "abc")
    monkeypatch.setenv("GCN_KAFKA_CLIENT_SECRET", "xyz")
    from piso.alerts.criteria import KafkaSettings
    from piso.alerts.listen import kafka_consumer

    kafka_consumer(KafkaSettings())
    first = dict(made)
    kafka_consumer(KafkaSettings())
    assert made["config"]["group.id"] == first["config"]["group.id"]  # the same group after a restart
    assert made["config"]["enable.auto.offset.store"] is False
    assert (made["client_id"], made["secret"], made["topics"]) == ("abc", "xyz", ["igwn.gwalert"])


def test_listen_replays_recorded_notices(alerts_dir, catalog, tmp_path, capsys):
    path = tmp_path / "piso.toml"
    path.write_text(f"[alerts]\ncatalog = '{catalog}'\nout = 'alerts'\n"
                    "[[telescope]]\ntelescope = 'vla'\ntime = '20min'\nno_calibrators = true\nquiet = true\n")
    (tmp_path / "junk.json").write_text("{}")
    files = [str(_notice_path(alerts_dir, n)) for n in ("preliminary", "retraction")] + [str(tmp_path / "junk.json")]
    assert main(["listen", "--config", str(path), "--replay", *files]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == "piso listen: 1 error, 1 planned, 1 retracted"
    assert any(ln.startswith("piso: error: ") and "junk.json" in ln and "superevent_id" in ln for ln in out)
    assert sorted(p.name for p in (tmp_path / "alerts" / "MS181101ab").glob("[0-9]*")) == ["01-PRELIMINARY",
                                                                                           "02-RETRACTION"]


def test_subprocess_contract_map_in_ecsv_out(map_server, catalog, tmp_path):
    """What a portal (SkyPortal/M4OPT style) relies on: a map URL in, an ECSV plan with units out."""
    import subprocess
    import sys

    import astropy.units as u
    from astropy.table import Table

    base, data, hits = map_server
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2]), "PISO_CACHE_DIR": str(tmp_path)}
    cmd = [sys.executable, "-c", "from piso.cli import entry_point; entry_point()", "plan"]
    opts = ["--catalog", str(catalog), "--time", "20min", "-q", "-o", str(tmp_path / "plan.ecsv")]
    proc = subprocess.run(cmd + [base + "bayestar.multiorder.fits", *opts], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    t = Table.read(tmp_path / "plan.ecsv", format="ascii.ecsv")
    for col, unit in (("ra_deg", u.deg), ("dec_deg", u.deg), ("exposure_s", u.s)):
        assert t[col].unit == unit
    assert {"name", "kind", "start_utc", "stop_utc"} <= set(t.colnames) and len(t) > 0
    assert t.meta["summary"]["event"] == "MS181101ab"
    opts[-1] = str(tmp_path / "other.ecsv")
    proc = subprocess.run(cmd + [base + "gone.fits", *opts], capture_output=True, text=True, env=env)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and proc.stderr.startswith("piso: error: ")
    assert "gone.fits: download failed: HTTP 404" in proc.stderr and not (tmp_path / "other.ecsv").exists()


def test_notice_folders_are_numbered_once_and_never_reused(alerts_dir, tmp_path_factory):
    """Any sequence of notices, repeats included: one new NN-TYPE folder per new notice, in order."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    pool = [read_notice(_notice_path(alerts_dir, n)) for n in NOTICES]
    pool.append(read_notice(alerts_dir / "MS181101ab-preliminary.avro"))  # the JSON preliminary again

    @settings(max_examples=25, deadline=None)
    @given(st.lists(st.integers(0, len(pool) - 1), max_size=12))
    def check(picks):
        out = tmp_path_factory.mktemp("seq")
        cfg = AlertConfig(out=out, catalog="unused.ecsv", criteria=Criteria(allow_mock=False))
        cfg.telescopes = [TelescopeSetup.from_dict({"telescope": "vla"})]
        new = []
        for i in picks:
            outcome = handle_notice(pool[i], cfg)
            if outcome.status == "duplicate":
                assert pool[i].key in {pool[j].key for j in new}
                continue
            new.append(i)
            assert outcome.folder.name == f"{len(new):02d}-{pool[i].alert_type}"
            assert (outcome.folder / "result.txt").read_text().count("\n") == 1
        folders = sorted((out / "MS181101ab").glob("[0-9]*")) if new else []
        assert [f.name for f in folders] == [f"{k:02d}-{pool[i].alert_type}" for k, i in enumerate(new, 1)]
        assert len({pool[i].key for i in new}) == len(new)

    check()
