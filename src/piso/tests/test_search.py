"""Search campaigns (piso.search): epochs, several telescopes, Treasure Map pointings.

The acceptance test plans VLA, MeerKAT and ATCA over four epochs on S230518h and checks,
independently of piso.visibility (astropy AltAz on every scan), that each epoch's schedule
is valid on its own date, that no galaxy is claimed by two telescopes and that every epoch
observes the same pointings.
"""

import json
import threading
import warnings
from http.server import BaseHTTPRequestHandler, HTTPServer

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import AltAz, SkyCoord
from astropy.io import fits
from astropy.time import Time

from piso.errors import PisoError
from piso.search import (campaign_targets, merger_time, network_requests, parse_epochs, parse_telescope,
                         plan_search, prepare_network)
from piso.search.epochs import epoch_start, scans_of
from piso.search.network import claimed_mask, overlap, region_ids

MAP = "S230518hbayestar.multiorder.fits"


def _targets(plan):
    return [p for p in plan.pointings if p.extra.get("kind", "target") == "target"]


def _map_catalog(skymaps, n, seed):
    """The test map's path and ``n`` galaxies uniform in its 90 % volume (skip without it)."""
    from piso.catalogs import uniform_in_volume
    from piso.localization import Localization

    path = skymaps / MAP
    if not path.is_file():
        pytest.skip(f"{path} not found")
    return path, uniform_in_volume(Localization.read(path), n, seed=seed)


@pytest.fixture(scope="module")
def campaign(skymaps):
    from piso.pipeline import PlanRequest
    from piso.schedule import ScheduleSettings
    from piso.calibrators.select import CalibratorSettings

    path, cat = _map_catalog(skymaps, 800, seed=7)
    base = PlanRequest(str(path), cat, time_budget=1.5 * u.h)
    specs = [parse_telescope(t) for t in ("vla", "meerkat:L", "atca:16cm:2h")]
    inputs = prepare_network(network_requests(base, specs))
    merger = merger_time(inputs[0].localization)
    epochs = parse_epochs(["3d", "14d", "60d", "150d"])
    settings = [ScheduleSettings(start=merger, max_seconds=0.1, calibrators=CalibratorSettings()) for _ in inputs]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = plan_search(inputs, settings, epochs=epochs, merger=merger, passes=1, order="value")
    return result


def test_merger_time_is_the_header_date(skymaps):
    from piso.localization import Localization

    path = skymaps / MAP
    if not path.is_file():
        pytest.skip(f"{path} not found")
    header = fits.getheader(path, 1)
    expected = Time(header["DATE-OBS"], scale="utc")
    got = merger_time(Localization.read(path))
    assert abs((got - expected).to_value(u.s)) < 1e-3
    assert merger_time(None, "2020-01-05T16:24:26") == Time("2020-01-05T16:24:26")
    with pytest.raises(PisoError, match="merger-time"):
        merger_time(None, "not a time")


def test_no_galaxy_claimed_twice(campaign):
    ids = region_ids(campaign.inputs[0])
    owners = np.zeros(len(ids), int)
    seen = []
    for row in campaign.plans:
        gal = np.concatenate([np.asarray(p.galaxies["id"]).astype(str) for p in _targets(row[0])] or [[]])
        assert len(gal) == len(set(gal))  # not twice within a telescope either
        seen.append(set(gal))
        owners += np.isin(ids, list(gal))
    assert owners.max() <= 1
    for a in range(len(seen)):
        for b in range(a + 1, len(seen)):
            assert not seen[a] & seen[b]
    assert campaign.summary["overlap"]["n_galaxies"] == 0
    # the probabilities of the pointings observed whole add up to the total reported
    whole = [{g for p in campaign_targets(row[0]) for g in np.asarray(p.galaxies["id"]).astype(str)}
             for row in campaign.plans]
    assert all(w <= s for w, s in zip(whole, seen))
    total = sum(campaign.inputs[0].problem.prob[np.isin(ids, list(w))].sum() for w in whole)
    assert campaign.summary["probability"] == pytest.approx(total, rel=1e-9)
    assert all(len(s) for s in seen)  # every telescope got something on this map


def test_every_epoch_observes_the_same_pointings(campaign):
    # (a pointing counts when all its scans are in the block: campaign_targets)
    for row in campaign.plans:
        first = {(p.name, round(p.ra_deg, 9), round(p.dec_deg, 9)) for p in campaign_targets(row[0])}
        assert first
        for plan in row[1:]:
            got = {(p.name, round(p.ra_deg, 9), round(p.dec_deg, 9)) for p in campaign_targets(plan)}
            assert got <= {(p.name, round(p.ra_deg, 9), round(p.dec_deg, 9)) for p in _targets(plan)}
            assert got == first, (plan.summary.get("left_out_pointings"), plan.summary.get("partial_pointings"), plan.summary.get("telescope"), plan.summary["epoch"])
            # same time on source and the same galaxies behind each pointing
            a = {p.name: p.exposure_s for p in campaign_targets(row[0])}
            b = {p.name: p.exposure_s for p in campaign_targets(plan)}
            assert a == pytest.approx(b)
    for ep in campaign.summary["epochs"]:
        for d in ep["telescopes"]:
            assert d["n_pointings"] == d["of"] and not d["missing"]


def test_every_epoch_schedule_is_valid_on_its_own_date(campaign):
    merger = campaign.merger
    for i, row in enumerate(campaign.plans):
        tel = campaign.inputs[i].telescope
        horizon = tel.elevation_limit.to_value(u.deg)
        block = campaign.inputs[i].request.time_budget.to_value(u.s)
        for e, plan in enumerate(row):
            s = plan.summary
            start = Time(s["start_utc"])
            earliest = merger + campaign.epochs[e].delay
            assert start >= earliest - 1 * u.s
            assert start <= earliest + 1 * u.day + 1 * u.h + 1 * u.s  # a later start may be tried (reobserve)
            scans = scans_of(plan)
            t0 = Time([sc["start_utc"] for sc in scans])
            t1 = Time([sc["stop_utc"] for sc in scans])
            assert np.all(t0[1:] >= t1[:-1] - 1e-3 * u.s)  # in order, no overlap
            assert t0[0] >= start - 1e-3 * u.s
            assert (t1[-1] - start).to_value(u.s) <= s["budget_s"] + 1e-3
            # the block: the first epoch's, times the depth, lengthened by at most 25 % (reported) when
            # slews and calibrators on another date do not leave room for every pointing
            want = block * campaign.epochs[e].depth
            assert want - 1e-6 <= s["budget_s"] <= (1.25 if e else 1.0) * want + 1e-6
            d = campaign.summary["epochs"][e]["telescopes"][i]
            assert d["block_s"] == pytest.approx(s["budget_s"])
            assert d["extended_s"] == pytest.approx(s["budget_s"] - want, abs=1e-6)
            ra = np.array([sc["ra_deg"] for sc in scans])
            dec = np.array([sc["dec_deg"] for sc in scans])
            assert np.all(dec >= tel.dec_min.to_value(u.deg) - 1e-9)
            assert np.all(dec <= tel.dec_max.to_value(u.deg) + 1e-9)
            for f in (0.0, 0.5, 1.0):  # start, middle and end of every scan
                times = t0 + f * (t1 - t0)
                altaz = SkyCoord(ra * u.deg, dec * u.deg).transform_to(AltAz(obstime=times, location=tel.location))
                assert np.all(altaz.alt.deg >= horizon - 0.05), (tel.name, e, altaz.alt.deg.min())
            # the date changes: the same fields are at other hour angles
            if e:
                prev = row[e - 1]
                assert scans[0]["start_utc"][:10] != scans_of(prev)[0]["start_utc"][:10]
            kinds = {sc["kind"] for sc in scans}
            assert "target" in kinds and len(kinds) > 1  # calibrators recomputed for the date


def test_sharing_beats_independent_union(campaign):
    ind = campaign.summary["independent"]
    ids = region_ids(campaign.inputs[0])
    prob = campaign.inputs[0].problem.prob
    again = overlap(campaign.network.independent, ids, prob)
    assert again["probability_union"] == pytest.approx(ind["probability_union"])
    masks = [claimed_mask(p, ids) for p in campaign.network.independent]
    assert ind["probability_sum"] == pytest.approx(sum(prob[m].sum() for m in masks))
    assert ind["probability_sum"] - ind["probability_union"] == pytest.approx(ind["probability_counted_twice"])
    # the first telescope in the order keeps its independent plan, so sharing never covers less than it
    first = campaign.network.order[0]
    assert campaign.summary["probability"] >= campaign.network.independent[first].summary["probability"] - 1e-12


def test_all_orders_keep_the_best(skymaps):
    """order='all' is at least every fixed order, and improvement passes never lose probability."""
    from piso.pipeline import PlanRequest
    from piso.schedule import ScheduleSettings
    from piso.search.network import plan_network

    path, cat = _map_catalog(skymaps, 250, seed=11)
    specs = [parse_telescope(t) for t in ("vla", "meerkat", "atca")]
    inputs = prepare_network(network_requests(PlanRequest(str(path), cat, time_budget=40 * u.min), specs))
    start = merger_time(inputs[0].localization) + 1 * u.day
    settings = [ScheduleSettings(start=start, max_seconds=0.02) for _ in inputs]
    allowed = [np.ones(len(inputs[0].problem), bool)] * 3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        best = plan_network(inputs, settings, allowed, order="all", passes=0)
        assert len(best.orders) == 6
        assert best.probability == pytest.approx(max(best.orders.values()))
        # (the ordering of each block is time-limited, so plans made again may differ slightly:
        # compare only within one call)
        fixed = plan_network(inputs, settings, allowed, order=[2, 0, 1], passes=0, independent=best.independent)
        assert list(fixed.orders) == ["atca>vla>meerkat"]
        improved = plan_network(inputs, settings, allowed, order=[2, 0, 1], passes=2, independent=best.independent)
        assert improved.probability >= improved.history[0][1] - 1e-12
        assert [h[1] for h in improved.history] == sorted(h[1] for h in improved.history)
        ind = plan_network(inputs, settings, allowed, strategy="independent", independent=best.independent)
    ids, prob = region_ids(inputs[0]), inputs[0].problem.prob
    for net in (best, fixed, improved):
        assert overlap(net.plans, ids, prob)["n_galaxies"] == 0
    assert ind.plans == best.independent


def test_deeper_epochs_scale_exposures(skymaps):
    from piso.pipeline import PlanRequest
    from piso.schedule import ScheduleSettings

    path, cat = _map_catalog(skymaps, 300, seed=3)
    inputs = prepare_network(network_requests(PlanRequest(str(path), cat, time_budget=1 * u.h),
                                              [parse_telescope("meerkat:L")]))
    merger = merger_time(inputs[0].localization)
    epochs = parse_epochs(["2d", "30d"], ["2"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = plan_search(inputs, [ScheduleSettings(start=merger, max_seconds=0.05)], epochs=epochs, merger=merger)
    a = {p.name: p.exposure_s for p in campaign_targets(res.plans[0][0])}
    b = {p.name: p.exposure_s for p in campaign_targets(res.plans[0][1])}
    assert set(b) <= set(a)
    for k in b:
        assert b[k] == np.ceil(2 * a[k])
    ep = res.summary["epochs"][1]
    assert ep["depth"] == 2 and ep["rms_factor"] == pytest.approx(2**-0.5)
    d = ep["telescopes"][0]
    assert d["n_pointings"] + len(d["missing"]) == d["of"]  # what is not observed is reported


def test_parse_errors():
    assert [e.label for e in parse_epochs(["3d", "14d", "60d", "150d"])] == ["3d", "14d", "60d", "150d"]
    assert parse_epochs(["12h", "2"])[1].delay == 2 * u.day
    assert [e.depth for e in parse_epochs(["1d", "2d", "3d"], ["4"])] == [1, 4, 4]
    for bad in (["3d", "2d"], ["-1d"], ["3 parsecs"]):
        with pytest.raises(PisoError, match="--epochs"):
            parse_epochs(bad)
    with pytest.raises(PisoError, match="--epoch-depth"):
        parse_epochs(["1d", "2d", "3d"], ["1", "2"])
    with pytest.raises(PisoError, match="--epoch-depth"):
        parse_epochs(["1d", "2d"], ["0"])
    s = parse_telescope("atca:16cm:6h")
    assert (s.name, s.band, s.time) == ("atca", "16cm", 6 * u.h)
    assert parse_telescope("vla").band is None
    with pytest.raises(PisoError, match="--telescope"):
        parse_telescope("vla:S:7.5h:x")
    with pytest.raises(PisoError, match="--telescope"):
        parse_telescope("vla:S:3GHz")


def test_network_requests_share_one_luminosity_limit(skymaps):
    from piso.pipeline import PlanRequest
    from piso.telescopes import get_telescope

    path, cat = _map_catalog(skymaps, 50, seed=1)
    specs = [parse_telescope(t) for t in ("vla", "meerkat", "atca")]
    reqs = network_requests(PlanRequest(str(path), cat), specs)
    assert [r.band for r in reqs] == ["S", "L", "16cm"]
    inputs = prepare_network(reqs)
    # independently: the luminosity each telescope reaches on axis at the reference distance in its
    # reference time (snr x rms), carried to 3 GHz with the request's spectral index (flat without one)
    alpha = getattr(reqs[0], "spectral_index", 0.0)
    lums = []
    for x in inputs:
        band = get_telescope(x.request.telescope).band(x.request.band)
        rms = band.rms_sqrt_time / np.sqrt(x.exposure.reference_time)
        lum = 4 * np.pi * x.exposure.reference_distance**2 * x.request.snr * rms
        lums.append(float((lum / (band.frequency / (3 * u.GHz)).decompose() ** alpha).to_value(u.erg / u.s / u.Hz)))
    assert lums == pytest.approx([lums[0]] * 3, rel=1e-2)  # (reference times may be whole seconds)
    t = {x.telescope.name: float(x.exposure.reference_time.to_value(u.s)) for x in inputs}
    assert t["meerkat"] < t["vla"] < t["atca"]
    with pytest.raises(PisoError, match="once"):
        network_requests(PlanRequest("x.fits", "y.csv"), [parse_telescope("vla"), parse_telescope("vla:L")])


def test_epoch_start_keeps_the_region_up():
    from piso.telescopes import get_telescope

    tel = get_telescope("vla")
    ra, dec, p = np.array([150.0, 152.0]), np.array([10.0, 12.0]), np.array([0.6, 0.4])
    t0 = Time("2026-03-01T00:00:00")
    start = epoch_start(tel, ra, dec, p, t0, 4 * 3600)
    assert t0 <= start <= t0 + 1 * u.day
    # independently: the block's mean elevation is near the best of the day's starts
    def mean_alt(t):
        times = t + np.linspace(0, 4, 9) * u.h
        aa = SkyCoord(ra[0] * u.deg, dec[0] * u.deg).transform_to(AltAz(obstime=times, location=tel.location))
        return np.mean(aa.alt.deg >= tel.elevation_limit.to_value(u.deg))
    best = max(mean_alt(t0 + h * u.h) for h in np.arange(0, 24, 0.5))
    assert mean_alt(start) >= best - 0.12


# --------------------------------------------------------------------------- Treasure Map

def test_treasuremap_pointings(campaign):
    from piso.export import treasuremap

    plans = [p for row in campaign.plans for p in row]
    doc = json.loads(treasuremap.render(plans, "S230518h", instrument_ids={"vla": 47}, snr=4.0))
    assert doc["graceid"] == "S230518h"
    n = sum(len({p.name for p in _targets(plan)}) for plan in plans)
    assert len(doc["pointings"]) == n
    for d in doc["pointings"]:
        assert d["status"] == "planned" and d["depth_unit"] == "flux_jy" and d["pos_angle"] == 0.0
        assert set(d) >= {"ra", "dec", "time", "depth", "band"}
        assert ("instrumentid" in d) == (d["instrument"] == "vla")
        Time(d["time"], format="isot")  # parses
    tel = {x.telescope.name: x.telescope.band(x.request.band) for x in campaign.inputs}
    expected_band = {"vla": "S", "meerkat": "L", "atca": "S"}  # 3 GHz, 1.28 GHz, 2.1 GHz
    for plan in plans:
        name = plan.summary["telescope"]
        firsts = {}
        total = {}
        for sc in scans_of(plan):
            if sc["kind"] == "target":
                firsts.setdefault(sc["name"], sc["start_utc"])
                total[sc["name"]] = total.get(sc["name"], 0.0) + sc["exposure_s"]
        rows = {d["piso"]["name"]: d for d in doc["pointings"]
                if d["instrument"] == name and d["piso"]["epoch"] == plan.summary["epoch"]["label"]}
        assert set(rows) == set(firsts)
        for k, d in rows.items():
            assert abs((Time(d["time"]) - Time(firsts[k])).to_value(u.s)) < 1e-3
            rms = tel[name].rms_sqrt_time.to_value(u.uJy * u.s**0.5) / np.sqrt(total[k]) * 1e-6
            assert d["depth"] == pytest.approx(4.0 * rms, rel=1e-9)
            assert d["band"] == expected_band[name]


def test_treasuremap_post_to_loopback():
    from piso.export import treasuremap

    got = {}

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self):  # noqa: N802
            got["token"] = self.headers.get("api_token")
            got["body"] = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.end_headers()
            self.wfile.write(b'{"pointing_ids": [1, 2]}')

        def log_message(self, *a):
            pass

    server = HTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{server.server_port}/api/v1/pointings"
        body = json.dumps({"graceid": "S1", "pointings": [
            {"ra": 1.0, "dec": 2.0, "instrumentid": 5, "instrument": "vla", "time": "2026-01-01T00:00:00.000000",
             "status": "planned", "depth": 1e-4, "depth_unit": "flux_jy", "band": "S", "pos_angle": 0.0,
             "piso": {"name": "P001"}}]})
        answer = treasuremap.post(body, "secret", url=url)
        assert answer == {"pointing_ids": [1, 2]}
        assert got["token"] == "secret" and got["body"]["api_token"] == "secret"
        assert got["body"]["graceid"] == "S1"
        assert "piso" not in got["body"]["pointings"][0] and "instrument" not in got["body"]["pointings"][0]
        with pytest.raises(PisoError, match="instrument id"):
            treasuremap.post(json.dumps({"graceid": "S1", "pointings": [{"ra": 1, "dec": 2, "instrument": "vla"}]}),
                             "secret", url=url)
        with pytest.raises(PisoError, match="token"):
            treasuremap.post(body, "", url=url)
    finally:
        server.shutdown()
        server.server_close()


def test_gwtm_band():
    from piso.export.treasuremap import gwtm_band

    assert [gwtm_band(f) for f in (0.15, 0.8, 1.28, 3.0, 5.5, 9.0, 22.0)] == ["VHF", "UHF", "L", "S", "C", "X", "other"]


# --------------------------------------------------------------------------- command line

def test_cli_search(skymaps, tmp_path, capsys):
    """Two telescopes, two epochs: one plan and one set of exports per telescope and epoch."""
    from piso.cli import main

    path, galaxies = _map_catalog(skymaps, 300, seed=5)
    cat = tmp_path / "cat.ecsv"
    galaxies.to_table().write(cat)
    args = ["plan", str(path), "--catalog", str(cat), "--telescope", "meerkat:L", "--telescope", "atca",
            "--time", "1h", "--epochs", "3d", "20d", "--no-calibrators", "-q", "-o", str(tmp_path / "plan.json"),
            "--export", "atca-sched", str(tmp_path / "s.sch"), "--export", "csv", str(tmp_path / "s.csv"),
            "--treasuremap", str(tmp_path / "tm.json")]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "galaxies claimed by two telescopes: 0" in out
    names = {p.name for p in tmp_path.iterdir()}
    for tel in ("meerkat", "atca"):
        for ep in ("3d", "20d"):
            assert f"plan.{tel}.{ep}.json" in names and f"s.{tel}.{ep}.csv" in names
    assert {"s.atca.3d.sch", "s.atca.20d.sch", "plan.search.json", "tm.json"} <= names
    assert "s.meerkat.3d.sch" not in names
    doc = json.loads((tmp_path / "tm.json").read_text())
    assert doc["graceid"] == "S230518h"
    summary = json.loads((tmp_path / "plan.search.json").read_text())
    assert [e["label"] for e in summary["epochs"]] == ["3d", "20d"]
    # nothing is overwritten without --force, and the refusal comes before the work
    before = (tmp_path / "tm.json").read_text()
    assert main(args) == 2
    assert "exists" in capsys.readouterr().err
    assert (tmp_path / "tm.json").read_text() == before
    assert main(args[:-2] + ["--method", "both", "--force"]) == 2
    assert "one method" in capsys.readouterr().err


def test_cli_single_telescope_unchanged(tmp_path, capsys):
    from piso.cli import main

    out = tmp_path / "p.json"
    assert main(["plan", "--example", "--telescope", "vla:S", "--time", "20min", "--no-schedule", "-q",
                 "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["summary"]["telescope"] == "vla" and doc["summary"]["band"] == "S"
    assert "epoch" not in doc["summary"]


# --------------------------------------------------------------------------- invariants

def _fake_plan(ids, prob, groups):
    from piso.plan import Plan, Pointing

    pts = []
    for k, members in enumerate(groups):
        g = {"id": np.asarray(ids)[members].astype(str), "ra_deg": np.zeros(len(members)),
             "dec_deg": np.zeros(len(members)), "distance_mpc": np.ones(len(members)),
             "offset_arcmin": np.zeros(len(members)), "beam_response": np.ones(len(members)),
             "probability": np.asarray(prob)[members], "time_needed_s": np.ones(len(members))}
        pts.append(Pointing(name=f"P{k + 1:03d}", ra_deg=0.0, dec_deg=0.0, exposure_s=60.0,
                            probability=float(np.sum(g["probability"])), beam_probability=0.0, galaxies=g))
    return Plan(pointings=pts, summary={})


try:
    from hypothesis import given, settings as hsettings, strategies as st
except ImportError:  # pragma: no cover
    given = None

if given is not None:
    @hsettings(max_examples=60, deadline=None)
    @given(st.integers(1, 40), st.lists(st.lists(st.lists(st.integers(0, 39), max_size=5), max_size=4),
                                        min_size=1, max_size=4), st.integers(0, 2**31 - 1))
    def test_overlap_accounting(n, plans_members, seed):
        rng = np.random.default_rng(seed)
        prob = rng.random(n)
        ids = np.array([f"g{i}" for i in range(n)])
        plans = []
        for groups in plans_members:
            groups = [sorted({m % n for m in g}) for g in groups]  # a galaxy once per pointing
            plans.append(_fake_plan(ids, prob, groups))
        ov = overlap(plans, ids, prob)
        masks = [claimed_mask(p, ids) for p in plans]
        count = np.sum(masks, axis=0)
        assert ov["probability_union"] == pytest.approx(prob[count > 0].sum())
        assert ov["probability_sum"] == pytest.approx(sum(prob[m].sum() for m in masks))
        assert ov["probability_sum"] - ov["probability_union"] == pytest.approx(ov["probability_counted_twice"])
        assert ov["n_galaxies"] == int(np.count_nonzero(count > 1))
        assert (ov["n_galaxies"] == 0) == all(not (masks[a] & masks[b]).any()
                                              for a in range(len(masks)) for b in range(a + 1, len(masks)))
        for p, m in zip(plans, masks):  # a plan claims exactly the galaxies of its pointings
            got = {g for q in p.pointings for g in q.galaxies["id"]}
            assert set(ids[m]) == got
