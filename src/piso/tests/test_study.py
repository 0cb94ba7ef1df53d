"""The simulation study (piso.study): population, catalogs, campaign invariants, resumption.

The end-to-end test simulates and localizes one event with BAYESTAR (ligo.skymap's
tools) at the fastest honest settings: two injections at <= 80 Mpc (loud, so
detected), PSDs sampled to 1024 Hz (``--f-max 1024``, the localization's sample
rate follows; ~10x cheaper than the 2048 Hz default here, unvalidated for
science), everything else as in the campaign; then the campaign on it through a
threaded LocalCluster.
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from piso.errors import PisoError
from piso.study import campaign as camp
from piso.study.catalogs import HOST_ID, event_catalog, n_gal_50, parse_catalog_spec
from piso.study.population import Population, draw_population
from piso.study.simulate import read_truth
from piso.study.tables import summary_numbers, table2, table2_markdown

HAVE_BAYESTAR = shutil.which("bayestar-localize-coincs") is not None
try:
    import distributed  # noqa: F401

    HAVE_DASK = True
except ImportError:
    HAVE_DASK = False


@pytest.fixture(scope="session")
def simulated(shared_data):
    path = shared_data / "simulated"
    if not (path / "truth.csv").exists():
        pytest.skip(f"no simulated maps in {path}")
    return path


def test_population_is_the_papers():
    cols = draw_population(Population(n=20000, seed=3))
    d = cols["distance"]
    assert d.max() <= 225 and d.min() >= 0
    # p(d) ~ d^2: the CDF is (d/225)^3, so the median is 225 * 0.5^(1/3) = 178.6 Mpc
    assert abs(np.median(d) - 225 * 0.5 ** (1 / 3)) < 2
    # isotropic: sin(dec) and cos(inclination) uniform
    assert abs(np.mean(np.sin(cols["latitude"]))) < 0.02
    assert abs(np.mean(np.cos(cols["inclination"]))) < 0.02
    assert np.all((cols["longitude"] >= 0) & (cols["longitude"] < 2 * np.pi))
    again = draw_population(Population(n=20000, seed=3))
    assert np.array_equal(again["distance"], d)


def test_n_gal_50_from_50mgc():
    density, n = n_gal_50()
    assert n == 14881
    assert density == pytest.approx(14881 / (4 / 3 * np.pi * 50**3))


def test_catalog_spec():
    assert parse_catalog_spec("synthetic:n50").density is None
    spec = parse_catalog_spec("synthetic:density=0.01:dmin=10:dmax=100:nohost")
    assert (spec.density, spec.distance_range, spec.host) == (0.01, (10.0, 100.0), False)
    with pytest.raises(PisoError):
        parse_catalog_spec("synthetic:density=-1")
    with pytest.raises(PisoError):
        parse_catalog_spec("/no/such/catalog.fits")


def test_synthetic_catalog_density_and_host(simulated):
    from piso.localization import Localization

    truth = {r["coinc_event_id"]: r for r in read_truth(simulated)}
    loc = Localization.read(simulated / "bns_hlv_design_0.multiorder.fits.gz")
    spec = parse_catalog_spec("synthetic:n50")
    cat, host = event_catalog(spec, loc, truth[0], 7)
    cat2, _ = event_catalog(spec, loc, truth[0], 7)
    assert np.array_equal(cat.ra_deg, cat2.ra_deg)  # seeded per event
    assert cat.id[host] == HOST_ID and cat.distance_mpc[host] == pytest.approx(truth[0]["distance_mpc"])
    others = np.arange(len(cat)) != host
    d = cat.distance_mpc[others]
    assert d.min() >= 40 and d.max() <= 300
    # without the 40-300 Mpc cut, the galaxies inside the 90 % volume have the density n_gal,50
    cat, host = event_catalog(parse_catalog_spec("synthetic:n50:dmin=0:dmax=10000"), loc, truth[0], 7)
    others = np.arange(len(cat)) != host
    d = cat.distance_mpc[others]
    inside = loc.in_credible_volume(cat.ra_deg[others], cat.dec_deg[others], d, 0.9)
    expected = n_gal_50()[0] * loc.credible_volume(0.9).to_value("Mpc3")
    assert abs(inside.sum() - expected) < 5 * np.sqrt(expected) + 0.05 * expected


def _check_rows(table, settings):
    planned = table[table["planned"]]
    budget = settings.time_budget_s
    for r in planned:
        for m in camp.METHODS:
            assert r[f"{m}_time_used_s"] <= budget + 1e-6
            assert r[f"{m}_n_pointings"] >= 1
            # no galaxy is claimed twice: counts are the plans' claimed galaxies
            assert r[f"{m}_n_galaxies"] == r[f"{m}_n_unique_galaxies"]
            assert r[f"{m}_n_galaxies"] <= r["n_galaxies_region"]
            assert 0 <= r[f"{m}_probability"] <= r["region_probability"] + 1e-9
            assert r[f"{m}_slew_deg"] >= 0
            if r[f"{m}_host_found"]:
                assert r["host_in_region"]
        assert r["probability_gain"] == pytest.approx(r["piso_probability"] - r["ranked_probability"])
    for r in table[~table["observable"]]:
        assert not r["planned"]


def test_event_row_matches_plans(simulated):
    """A campaign row holds what the pipeline's own plans give for the same inputs."""
    from piso.localization import Localization
    from piso.pipeline import prepare, run

    events, _ = camp.find_events([simulated])
    ev = next(e for e in events if e.truth["coinc_event_id"] == 20)
    settings = camp.CampaignSettings(incompleteness=True, flanking=0.25)
    row = camp.run_event(ev, settings)["row"]
    assert row["planned"]
    loc = Localization.read(ev.skymap)
    cat, _host = event_catalog(parse_catalog_spec(settings.catalog), loc, ev.truth, ev.key)
    inputs = prepare(settings.request(ev.skymap, cat))
    for m in ("piso", "ranked"):
        plan = run(inputs, "ranked-slowest" if m == "ranked" else m)  # the campaign's "ranked"
        assert row[f"{m}_n_pointings"] == len(plan.pointings)
        assert row[f"{m}_n_galaxies"] == plan.n_galaxies
        assert row[f"{m}_probability"] == pytest.approx(plan.probability)
        assert row[f"{m}_time_used_s"] == pytest.approx(plan.time_used_s)
        ids = set(np.concatenate([p.galaxies["id"] for p in plan.pointings]))
        assert row[f"{m}_host_found"] == (HOST_ID in ids)
    # scoring the full PISO plan with the full catalog finds at least what it claimed
    from piso.study.incompleteness import score_with_catalog

    plan = run(inputs, "piso")
    p_all, n_all, _, _ = score_with_catalog(inputs, [(p.ra_deg, p.dec_deg, p.exposure_s)
                                                     for p in plan.pointings])
    assert p_all >= plan.probability - 1e-12 and n_all >= plan.n_galaxies
    assert row["inc_removed"] > 0 and row["inc_time_used_s"] <= settings.time_budget_s
    assert row["inc_probability"] <= row["region_probability"] + 1e-9
    assert row["flank_time_used_s"] <= settings.time_budget_s + 1e-6


@pytest.mark.skipif(not (HAVE_BAYESTAR and HAVE_DASK), reason="needs ligo.skymap tools and distributed")
def test_end_to_end_simulate_localize_campaign_resume(tmp_path):
    from piso.study.simulate import SimulationSettings, pending_events, simulate

    sim = tmp_path / "sim"
    settings = SimulationSettings(population=Population(n=2, seed=5, max_distance_mpc=80),
                                  localize_f_high=1024)
    res = simulate(sim, settings, workers=1, threads=2, limit=1, progress=False, log=lambda m: None)
    assert res["detected"] >= 1 and res["localized_now"] == 1 and res["failed_now"] == 0
    assert len(pending_events(sim)) == res["detected"] - 1
    assert not list((sim / "skymaps").glob(".tmp-*"))  # no leftover partial map
    # a second run with other settings is refused, not mixed in
    with pytest.raises(PisoError):
        simulate(sim, SimulationSettings(population=Population(n=3, seed=5)), limit=0,
                 progress=False, log=lambda m: None)

    out = tmp_path / "res"
    cs = camp.CampaignSettings(dec_min=-90, incompleteness=True)
    r1 = camp.run_campaign([sim], out, cs, workers=1, processes=False, progress=False,
                           log=lambda m: None)
    t = r1["table"]
    assert r1["events"] == 1 and len(t) == 1 and r1["planned_now"] == 1 and not r1["failed"]
    _check_rows(t, cs)
    assert t["planned"][0]
    files = sorted((out / "events").glob("*.json"))
    assert len(files) == 1
    stamp = files[0].stat().st_mtime_ns

    # resumption: nothing redone; a stray temporary file (a killed write) is never a row
    (out / "events" / f".{files[0].name}.999.123.tmp").write_text('{"row": {"event": "partial"')
    r2 = camp.run_campaign([sim], out, cs, workers=1, processes=False, progress=False,
                           log=lambda m: None)
    assert r2["planned_now"] == 0 and files[0].stat().st_mtime_ns == stamp
    assert list(r2["table"]["event"]) == list(t["event"])
    from astropy.table import Table

    on_disk = Table.read(out / "campaign.ecsv")
    assert len(on_disk) == 1 and on_disk["piso_n_galaxies"][0] == t["piso_n_galaxies"][0]
    # a finished event removed (as if never done) is done again, identically (seeded)
    files[0].unlink()
    r3 = camp.run_campaign([sim], out, cs, workers=1, processes=False, progress=False,
                           log=lambda m: None)
    assert r3["planned_now"] == 1
    for k in ("piso_probability", "ranked_probability", "piso_n_galaxies", "rankc_n_galaxies"):
        assert r3["table"][k][0] == pytest.approx(t[k][0])
    # other settings in the same folder are refused
    with pytest.raises(PisoError):
        camp.run_campaign([sim], out, camp.CampaignSettings(time_budget_s=3600), workers=1,
                          processes=False, progress=False, log=lambda m: None)
    t2 = table2(r3["table"])
    assert sum(t2["n_events"]) <= 1
    assert "PISO" in table2_markdown(t2)
    assert summary_numbers(r3["table"])["n_events"] == 1


def test_campaign_tables_and_figures_on_shared_maps(simulated, tmp_path):
    """The shared 21 maps through run_event (no Dask): invariants, Table 2 and the figures."""
    from astropy.table import Table

    from piso.cli.campaign import write_outputs

    events, listed = camp.find_events([simulated])
    assert listed == len(events) == 21
    cs = camp.CampaignSettings(incompleteness=True)
    out = tmp_path / "res"
    (out / "events").mkdir(parents=True)
    picks = [e for e in events if e.truth["coinc_event_id"] in (2, 10, 12, 24, 38, 40)]
    for e in picks:
        camp.run_event(e, cs, out)
    t = camp.gather(out)
    assert len(t) == len(picks)
    _check_rows(t, cs)
    assert not t["observable"][list(t["event"]).index("simulated-2")]  # Dec -45: not for the VLA
    summary, written = write_outputs(out, Table.read(out / "campaign.ecsv"), figures=True)
    assert summary["n_events"] == int(np.sum(t["planned"]))
    names = {Path(w).name for w in written}
    assert {"table2.ecsv", "table2.md", "fig6_comparison.png", "fig4_single_event.png",
            "fig7_incompleteness.png", "fig3_population.png"} <= names
    doc = json.loads(next((out / "events").glob("simulated-12.json")).read_text())
    c = doc["curves"]["piso"]
    assert len(c["slew_deg"]) == doc["row"]["piso_n_pointings"]
    assert c["probability"][-1] == pytest.approx(doc["row"]["piso_probability"])
    assert c["slew_deg"][-1] == pytest.approx(doc["row"]["piso_slew_deg"])


def test_resume_accepts_a_folder_made_before_a_setting_existed():
    """A simulation folder recorded without a later setting resumes when that setting is at its default."""
    from piso.study.simulate import SimulationSettings, same_settings

    doc = SimulationSettings().to_dict()
    old = {k: v for k, v in doc.items() if k != "host_weight"}
    assert same_settings(old, doc)
    assert not same_settings(old, dict(doc, host_weight="uniform"))
    assert not same_settings(dict(doc, psd="other"), doc)


def test_bundled_piso_simulate_maps_hold_their_sources():
    """The maps made by piso simulate kept as test data are 3D and consistent with their truth."""
    import csv
    from pathlib import Path

    from piso.localization import Localization

    folder = Path(__file__).parent / "data" / "simulated"
    rows = list(csv.DictReader(open(folder / "truth.csv")))
    assert len(rows) == 3
    for row in rows:
        loc = Localization.read(folder / row["file"])
        assert loc.is_3d
        ra, dec, d = float(row["ra_deg"]), float(row["dec_deg"]), float(row["distance_mpc"])
        assert 0 < d <= 225
        # the true position has non-zero density and the posterior distance is in the right range
        assert loc.volume_density([ra], [dec], [d])[0] > 0
        mean, std = loc.distance_summary()
        assert abs(mean.value - d) < 5 * std.value
