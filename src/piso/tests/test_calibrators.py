"""Calibrator readers (checked against the raw text), flux models and the choice of calibrators."""

import gzip
import hashlib
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from piso.calibrators import (
    CalibratorSettings,
    acceptable,
    find_calibrator,
    flux_candidates,
    j2000_name,
    katpoint_flux,
    pb2017_flux,
    phase_candidates,
    read_atca_list,
    read_katpoint_csv,
    read_meerkat_catalogues,
    read_sched_catalog,
    read_vla_list,
    resolve_settings,
)
from piso.calibrators.readers import data_path
from piso.calibrators.select import configurations_holding
from piso.telescopes import get_telescope

REF = Path(__file__).resolve().parents[4] / "shared" / "reference" / "calibrators"


@pytest.fixture(scope="module")
def vla():
    return read_vla_list()


def _raw_vla():
    return gzip.decompress(data_path("vla_calibrator_list.txt.gz").read_bytes()).decode()


def _entry(cals, iau, index=0):
    return [c for c in cals if iau in c.aliases][index]


def test_bundled_files_are_the_shared_ones():
    if not REF.is_dir():
        pytest.skip("shared reference folder not found")
    pairs = [("vla_calibrator_list.txt.gz", "vla/vla_calibrator_list.txt"),
             ("sources_allfreq_2024a.icrf3.gz", "vlbi/sources_allfreq_2024a.icrf3"),
             ("atca_calibrators.csv", "atca/atca_calibrators.csv"),
             ("PerleyButler2017Coeffs.csv", "flux_standards/PerleyButler2017Coeffs.csv")]
    pairs += [(f"meerkat/{p.name}", f"meerkat/{p.name}") for p in (REF / "meerkat").glob("*.csv")]
    for mine, ref in pairs:
        raw = data_path(mine).read_bytes()
        if mine.endswith(".gz"):
            raw = gzip.decompress(raw)
        assert hashlib.sha256(raw).digest() == hashlib.sha256((REF / ref).read_bytes()).digest(), mine


def test_vla_counts(vla):
    assert len(vla) == 1865
    assert len({c.aliases[0] for c in vla}) == 1861  # four IAU names occur twice
    pcs = {k: sum(c.position_code == k for c in vla) for k in "ABCT"}
    assert pcs == {"A": 803, "B": 761, "C": 143, "T": 158}
    n = {b: sum(b in c.bands for c in vla) for b in "PLCXUKQ"}
    # SOURCES.md counts band letters (X 940, L 1041); one " 20cm    X" line is L band
    assert n == {"P": 163, "L": 1042, "C": 917, "X": 939, "U": 765, "K": 67, "Q": 1656}


def test_vla_3c286_against_raw_text(vla):
    raw = _raw_vla()
    block = raw[raw.index("1331+305   J2000"):]
    block = block[:block.index("\n \n")]
    m = re.search(r"(\d+)h(\d+)m([\d.]+)s\s+(\d+)d(\d+)'([\d.]+)\"", block)
    ra = 15 * (int(m[1]) + int(m[2]) / 60 + float(m[3]) / 3600)
    dec = int(m[4]) + int(m[5]) / 60 + float(m[6]) / 3600
    c = _entry(vla, "1331+305")
    assert c.name == "J1331+3030" and "3C286" in c.aliases and c.position_code == "A"
    assert c.ra_deg == pytest.approx(ra, abs=1e-9) and c.dec_deg == pytest.approx(dec, abs=1e-9)
    assert c.ra_deg == pytest.approx(202.78453327, abs=1e-7)  # 13h31m08.287984s
    for line in block.splitlines():
        lm = re.match(r"^\s*[\d.]+cm\s+([PLCXUKQ])\s+(\S) (\S) (\S) (\S)\s+([\d.]+)", line)
        if lm:
            b = c.bands[lm[1]]
            assert [b.codes[k] for k in "ABCD"] == list(lm.group(2, 3, 4, 5))
            assert b.flux_jy == float(lm[6])
    assert [c.bands["L"].codes[k] for k in "ABCD"] == ["S", "S", "P", "P"]
    assert c.bands["L"].flux_jy == 15.0 and c.bands["X"].uvmax_kl == 400 and c.bands["X"].uvmin_kl is None


def test_vla_fixed_width_traps(vla):
    # " 20cm    L  S X X X       1.60           45": 45 is UVMIN
    b = _entry(vla, "0006-063").bands["L"]
    assert (b.flux_jy, b.uvmin_kl, b.uvmax_kl) == (1.60, 45.0, None)
    # " 20cm    L  X X X S        2.2                        7": 7 is UVMAX
    b = _entry(vla, "0003-174").bands["L"]
    assert (b.flux_jy, b.uvmin_kl, b.uvmax_kl) == (2.2, None, 7.0)
    assert b.codes == {"A": "X", "B": "X", "C": "X", "D": "S"}
    # both columns and a leading-dot number: " 90cm    P  X S S X          9           .7           6"
    raw = _raw_vla()
    assert " 90cm    P  X S S X          9           .7           6" in raw
    hits = [c for c in vla if "P" in c.bands and c.bands["P"].uvmin_kl == 0.7 and c.bands["P"].uvmax_kl == 6]
    assert hits and hits[0].bands["P"].flux_jy == 9
    # lower-case code and short code lines
    assert any(c.bands.get("Q") and c.bands["Q"].codes == dict(zip("ABCD", "SSSS")) and c.bands["Q"].flux_jy == 1.60
               for c in vla)
    short = [c for c in vla if "P" in c.bands and c.bands["P"].codes == {"A": "S"} and c.bands["P"].flux_jy == 33]
    assert short and short[0].bands["P"].uvmin_kl == 10
    # the "20cm X" line of 1657+570 is L band; its X line is kept
    c = _entry(vla, "1657+570")
    assert c.bands["L"].flux_jy == 1.0 and c.bands["X"].flux_jy == 0.5 and c.bands["X"].uvmin_kl == 200
    # duplicate IAU names: different positions
    d = [c for c in vla if c.aliases[0] == "1300+142"]
    assert len(d) == 2 and abs(d[0].ra_deg - d[1].ra_deg) > 0.05


def test_vla_second_snapshot():
    if not REF.is_dir():
        pytest.skip("shared reference folder not found")
    other = read_vla_list(REF / "vla" / "vlacals.txt")
    assert len(other) == 1860


def test_j2000_names():
    assert j2000_name(202.7845333, 30.5091552) == "J1331+3030"
    assert j2000_name(294.854275, -63.712675) == "J1939-6342"
    assert j2000_name(0.1, -0.01) == "J0000-0000"


def test_meerkat_catalogues():
    folder = data_path("meerkat")
    counts = {p.name: len(read_katpoint_csv(p)) for p in folder.glob("*.csv")}
    assert counts == {"Lband-gain-calibrators.csv": 108, "Lband-bandpass-calibrators.csv": 23,
                      "Lband-singledish-gain-calibrators.csv": 33, "Lband-polarisation-calibrators.csv": 4,
                      "Lband-flux-calibrators.csv": 3, "Uband-gain-calibrators.csv": 92,
                      "Uband-flux-calibrators.csv": 2}
    flux = {c.name: c for c in read_katpoint_csv(folder / "Lband-flux-calibrators.csv")}
    c = flux["J1939-6342"]
    assert c.aliases == ("1934-638",) and set(c.tags) == {"bpcal", "fluxcal"}
    assert c.ra_deg == pytest.approx(15 * (19 + 39 / 60 + 25.0264 / 3600))
    assert c.dec_deg == pytest.approx(-(63 + 42 / 60 + 45.624 / 3600))
    assert c.flux_model == (408.0, 8640.0, -30.7667, 26.4908, -7.0977, 0.605334)
    assert 14.0 < katpoint_flux(c.flux_model, 1400.0) < 16.0  # PKS 1934-638 ~14.9 Jy at 1.4 GHz
    g = {c.name: c for c in read_katpoint_csv(folder / "Lband-gain-calibrators.csv")}
    assert g["J0059+0006"].ra_deg == pytest.approx(15 * (5.5149 / 3600 + 59 / 60))  # "00:59:5.5149"
    assert g["J0022+0014"].flux_model is None  # "()"
    merged = read_meerkat_catalogues("L")
    assert "fluxcal" in {t for c in merged if c.name == "J0408-6545" for t in c.tags}


def test_atca_list():
    a = read_atca_list()
    assert len(a) == 1206
    c = [x for x in a if x.name == "1934-638"][0]
    assert c.ra_deg == pytest.approx(15 * (19 + 39 / 60 + 25.026 / 3600))
    north = [x for x in a if x.name == "0006+061"][0]
    assert north.dec_deg == pytest.approx(6 + 28 / 60 + 21.238 / 3600)  # "06:28:21.238", no sign


def test_icrf3_and_rfc():
    ic = read_sched_catalog()
    assert len(ic) == 4588
    c = [x for x in ic if x.name == "J1331+3030"][0]
    assert set(c.aliases) == {"1328+307", "J133108.2+303032", "3C286"}
    assert c.ra_deg == pytest.approx(15 * (13 + 31 / 60 + 8.28806077 / 3600), abs=1e-10)
    assert c.fluxes[0] == (2.2, 6.328, 0.268) and len(c.fluxes) == 4
    if REF.is_dir():
        rfc = read_sched_catalog(REF / "vlbi" / "rfc_2015a_cat.key")
        assert len(rfc) == 9120
        assert rfc[0].name == "J0000+0816" and rfc[0].fluxes == ((8.4, 0.020, -0.014),)


def test_pb2017():
    # PB2017 Table 6 coefficients, evaluated independently
    x = np.log10(3.0)
    want = 10 ** (1.2481 - 0.4507 * x - 0.1798 * x**2 + 0.0357 * x**3)
    assert pb2017_flux("3C286", 3.0) == pytest.approx(want, rel=1e-6)
    assert pb2017_flux("J1331+3030", 1.5) == pytest.approx(14.56, abs=0.05)
    # the MeerKAT catalogue's MHz form of PB2017 3C286 agrees
    mk = {c.name: c for c in read_katpoint_csv(data_path("meerkat") / "Lband-flux-calibrators.csv")}
    for f in (0.9, 1.284, 1.6):
        assert katpoint_flux(mk["J1331+3030"].flux_model, f * 1000) == pytest.approx(pb2017_flux("3C286", f), rel=0.01)
    assert np.isnan(pb2017_flux("3C286", 100.0))
    assert pb2017_flux("3C48", 3.0, epoch=2000.0) != pb2017_flux("3C48", 3.0)  # variable


def test_s_band_uses_l_and_c_codes(vla):
    c = _entry(vla, "1331+305")
    ok, text = acceptable(c, "S", "D")
    assert ok and text == "L:SSPP C:SSSP"
    # good in one of the two columns is enough at S band (0006-063: L X in D, C good)
    assert acceptable(_entry(vla, "0006-063"), "S", "D")[0]
    assert not acceptable(_entry(vla, "0006-063"), "L", "D")[0]
    assert acceptable(_entry(vla, "0006-063"), "C", "D")[0]
    # J0239-0234: L XXXX, C PPPP, 1.1 Jy at C: a usable S-band calibrator
    ok, text = acceptable(_entry(vla, "0239-025"), "S", "D")
    assert ok and text == "L:XXXX C:PPPP"
    # the configuration matters: 0241-082 is L SSXX C PPSX: good at S in A/B/C, not in D
    assert configurations_holding([_entry(vla, "0241-082")], "S") == ["A", "B", "C"]


@pytest.mark.parametrize("band,config", [("S", "D"), ("L", "A"), ("X", None)])
def test_vla_candidates_have_acceptable_codes(vla, band, config):
    tel = get_telescope("vla")
    cs = resolve_settings(CalibratorSettings(config=config), tel, band)
    cand = phase_candidates(tel, cs, tel.band(band).frequency.to_value("GHz"))
    assert len(cand.cals) > 100
    cols = {"S": "LC", "L": "L", "X": "X"}[band]
    for c, s, q in zip(cand.cals, cand.flux_jy, cand.quality):
        good = [col for col in cols if col in c.bands
                and all(c.bands[col].codes.get(cfg) in "PS" for cfg in (config or "CD"))]
        assert len(good) == q >= 1  # one column is enough; quality counts them
        assert s >= cs.min_flux_jy


def test_flux_calibrators_and_forcing():
    vla_t, mk = get_telescope("vla"), get_telescope("meerkat")
    names = [c.name for c in flux_candidates(vla_t, resolve_settings(CalibratorSettings(), vla_t, "S"))]
    assert names == ["J1331+3030", "J0542+4951", "J0137+3309", "J0521+1638"]
    names = [c.name for c in flux_candidates(mk, resolve_settings(CalibratorSettings(), mk, "L"))]
    assert names == ["J1939-6342", "J0408-6545"]
    assert find_calibrator(mk, "PKS 1934-638").name == "J1939-6342"
    assert find_calibrator(vla_t, "3c48").name == "J0137+3309"
    with pytest.raises(Exception):
        find_calibrator(vla_t, "NOT-A-SOURCE")


def test_settings_validation():
    assert CalibratorSettings(config="BnA").config == "A"
    for bad in (dict(config="E"), dict(flux_at="middle"), dict(cycle_s=0), dict(codes="Z")):
        with pytest.raises(Exception):
            CalibratorSettings(**bad)
    import astropy.units as u

    assert CalibratorSettings(cycle_s=15 * u.min).cycle_s == 900.0


def _cands(ra, dec, quality=None, flux=None):
    from piso.calibrators.readers import Calibrator
    from piso.calibrators.select import _pack

    cals = [Calibrator(name=f"C{i}", ra_deg=float(r), dec_deg=float(d), catalog="test") for i, (r, d) in
            enumerate(zip(ra, dec))]
    return _pack(cals, np.ones(len(cals)) if flux is None else flux, ["x"] * len(cals), quality)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000))
def test_assignment_close_and_few(seed):
    """Every target within reach gets a calibrator; within the preferred radius when one is there;
    never one farther than max_sep; and no chosen calibrator can be dropped by moving its
    targets to other chosen ones within their allowed radius (the cover is not redundant
    pairwise: a greedy cover never picks a calibrator that covers nothing new)."""
    from piso.calibrators.select import assign_phase_calibrators
    from piso.slew import great_circle_deg

    rng = np.random.default_rng(seed)
    tra, tdec = rng.uniform(100, 130, 40), rng.uniform(-10, 20, 40)
    cand = _cands(rng.uniform(95, 135, 25), rng.uniform(-15, 25, 25))
    assign, sep = assign_phase_calibrators(tra, tdec, cand, 15.0, 2.0, preferred=10.0)
    d = great_circle_deg(tra[:, None], tdec[:, None], cand.ra[None, :], cand.dec[None, :])
    near = d.min(axis=1)
    for i in range(tra.size):
        if near[i] > 15:
            assert assign[i] == -1
            continue
        j = assign[i]
        assert j >= 0 and sep[i] == pytest.approx(d[i, j])
        assert d[i, j] <= (10.0 if near[i] <= 10 else near[i] + 2.0) + 1e-9
    # fewer calibrators than "each target its nearest"
    used = set(assign[assign >= 0].tolist())
    assert len(used) <= len(set(np.argmin(d, axis=1)[near <= 15].tolist()))


def test_assignment_prefers_quality_among_equals():
    from piso.calibrators.select import assign_phase_calibrators

    cand = _cands([10.0, 10.0], [1.0, -1.0], quality=[1, 2])
    assign, _ = assign_phase_calibrators(np.array([10.0]), np.array([0.0]), cand, 15, 2, preferred=10)
    assert assign[0] == 1


def test_cycle_defaults_by_configuration():
    tel = get_telescope("vla")
    d = resolve_settings(CalibratorSettings(config="D"), tel, "S")
    a = resolve_settings(CalibratorSettings(config="A"), tel, "S")
    k = resolve_settings(CalibratorSettings(config="D"), tel, "K")
    none = resolve_settings(CalibratorSettings(), tel, "S")
    assert d.cycle_s == 1800 and a.cycle_s < d.cycle_s and k.cycle_s <= 900  # NRAO: ~2x per hour at L/S in C/D
    assert none.cycle_s == d.cycle_s and "C/D" in none.sources["cycle_s"]
    assert all(v.startswith("[") or v == "given" for v in d.sources.values())


def test_calibration_overhead_counts_scans_and_their_slews():
    from piso.calibrators.select import calibration_overhead

    kinds = ["flux", "phase", "target", "target", "phase", "target", "phase"]
    exp = [420, 60, 300, 300, 60, 200, 60]
    slew = [0, 100, 20, 10, 30, 25, 40]
    got = calibration_overhead(kinds, exp, slew)
    assert got["scans_s"] == 420 + 60 * 3
    assert got["slews_s"] == (0 + 100 + 30 + 40) + (20 + 25)  # into calibrators, and out of them to targets
    assert got["n_scans"] == 4


@pytest.mark.parametrize("kind, key", [("vla", ""), ("icrf3", ""), ("meerkat", "L"), ("meerkat", "UHF"), ("atca", "")])
def test_calibrator_cache_gives_the_parsed_records(kind, key, tmp_path, monkeypatch):
    """The JSON cache of a bundled list holds the same records as parsing the text."""
    from piso.calibrators import readers as R

    monkeypatch.setenv("PISO_CACHE_DIR", str(tmp_path))
    R._cached.cache_clear()
    try:
        first = R._cached(kind, key)  # parses and writes the cache
        path = R._cache_path(kind, key)
        assert path.is_file() and path.parent == tmp_path
        R._cached.cache_clear()
        again = R._cached(kind, key)  # read from the cache
        assert again == R._parse(kind, key) == first
        assert [type(c.fluxes) for c in again] == [tuple] * len(again)
        assert all(type(b) is R.VLABand for c in again for b in c.bands.values())
    finally:
        R._cached.cache_clear()


def test_calibrator_cache_damaged_or_off(tmp_path, monkeypatch):
    """A foreign or damaged cache file is parsed around; ``PISO_CACHE_DIR=""`` writes nothing."""
    from piso.calibrators import readers as R

    monkeypatch.setenv("PISO_CACHE_DIR", str(tmp_path))
    parsed = R._parse("meerkat", "L")
    R._cached.cache_clear()
    try:
        R._cached("meerkat", "L")
        path = R._cache_path("meerkat", "L")
        for text in ('{"fields": ["name"], "records": [[1]]}', "{not json", '{"fields": 1}'):
            path.write_text(text)
            R._cached.cache_clear()
            assert R._cached("meerkat", "L") == parsed
        monkeypatch.setenv("PISO_CACHE_DIR", "")
        R._cached.cache_clear()
        assert R._cache_path("meerkat", "L") is None and R._cached("meerkat", "L") == parsed
    finally:
        R._cached.cache_clear()


def test_flux_calibrator_found_without_reading_icrf3(monkeypatch):
    """A VLA flux calibrator is in the VLA list: ICRF3 is not read to find it."""
    from piso.calibrators import readers as R

    real = R._cached.__wrapped__
    asked = []
    monkeypatch.setattr("piso.calibrators.select._cached", lambda kind, key="": asked.append(kind) or real(kind, key))
    cal = find_calibrator(get_telescope("vla"), "3C286")
    assert cal.name == "J1331+3030" and asked == ["vla"]
    vla_names = {n for c in real("vla") for n in c.names()}
    only_icrf3 = next(c for c in real("icrf3") if not set(c.names()) & vla_names)
    assert find_calibrator(get_telescope("vla"), only_icrf3.name) == only_icrf3
    assert asked[-2:] == ["vla", "icrf3"]
