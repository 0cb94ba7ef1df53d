"""Exporters: every file parses back, independently of the writer, to what was planned."""

import json
import math
import os
import re
from pathlib import Path

import astropy.units as u
import numpy as np
import pytest
import yaml
from astropy.coordinates import Angle
from astropy.table import Table
from hypothesis import given, settings, strategies as st

from piso.errors import PisoError
from piso.slew import great_circle_deg
from piso.telescopes import get_telescope
from piso.export import FORMATS, atca, atca_mosaic, example_schedule, export_schedule, meerkat, tables, vla

EXAMPLES = Path(__file__).resolve().parents[4] / "shared" / "reference" / "telescopes" / "examples"
TOL_ARCSEC = 0.1

# RA and Dec that stress rounding: wrap at 0/360, poles, the equator, a second's edge.
ras = st.one_of(
    st.floats(0, 360, exclude_max=True),
    st.sampled_from([0.0, 1e-9, 359.9999999, 360 - 1e-12, 15 - 1e-9, 180.0, 0.0041666]),
)
decs = st.one_of(
    st.floats(-90, 90),
    st.sampled_from([-90.0, 90.0, 89.9999999, -89.9999999, -1e-9, 0.0, 1e-9, -0.5, 29.99999999]),
)
positions = st.lists(st.tuples(ras, decs), min_size=1, max_size=12)
kinds_ = st.sampled_from(["target", "target", "phase", "flux", "bandpass"])
exposures = st.floats(0.5, 20000)


def make_schedule(pos, kinds=None, exposure=None, telescope="vla", band="S", **meta):
    """A schedule table with unique names, one row per (ra, dec) in ``pos``."""
    n = len(pos)
    table = Table()
    table["name"] = [f"P{i:03d}" for i in range(n)]
    table["ra_deg"] = [p[0] for p in pos]
    table["dec_deg"] = [p[1] for p in pos]
    table["kind"] = kinds or ["target"] * n
    table["exposure_s"] = exposure or [600.0] * n
    table.meta.update(telescope=telescope, band=band, event="S250101a", start_utc="2025-01-02T01:00:00", **meta)
    return table


def coord_error_arcsec(ra_text, dec_text, ra, dec):
    """Coordinate differences (RA as a coordinate, not on-sky) in arcsec."""
    ra_back = Angle(ra_text, unit=u.hourangle).deg
    dec_back = Angle(dec_text, unit=u.deg).deg
    dra = (ra_back - ra + 180) % 360 - 180
    return abs(dra) * 3600, abs(dec_back - dec) * 3600


def assert_sexagesimal(ra_text, dec_text, ra_decimals, dec_decimals):
    """Fields in range: hours < 24, minutes and seconds < 60, |dec| <= 90."""
    m = re.fullmatch(rf"(\d\d):(\d\d):(\d\d)\.\d{{{ra_decimals}}}", ra_text)
    assert m, ra_text
    assert int(m[1]) < 24 and int(m[2]) < 60 and int(m[3]) < 60, ra_text
    m = re.fullmatch(rf"([+-]?)(\d\d):(\d\d):(\d\d)\.\d{{{dec_decimals}}}", dec_text)
    assert m, dec_text
    assert int(m[3]) < 60 and int(m[4]) < 60, dec_text
    assert Angle(dec_text, unit=u.deg).deg <= 90 + 1e-12


# --- VLA SCT source list --------------------------------------------------------------------


def sct_data_lines(text):
    lines = text.splitlines()
    assert lines[0].startswith("* ") and ";" not in lines[0]
    return [ln for ln in lines[1:] if ln.strip() and not ln.startswith("#")]


@settings(max_examples=80, deadline=None)
@given(positions)
def test_sct_lines_and_coordinates_round_trip(pos):
    sched = make_schedule(pos)
    data = sct_data_lines(vla.render(sched))
    assert len(data) == len(pos)
    for line, (ra, dec) in zip(data, pos):
        assert line.count(";") == 10 and line.endswith(";")
        fields = line.split(";")[:10]
        assert fields[2] == "Equatorial" and fields[3] == "J2000"
        assert_sexagesimal(fields[4], fields[5], 3, 2)
        assert max(coord_error_arcsec(fields[4], fields[5], ra, dec)) <= TOL_ARCSEC


def test_sct_calibrators_groups_names_and_scan_comments():
    sched = example_schedule("vla")
    text = vla.render(sched)
    data = [ln.split(";") for ln in sct_data_lines(text)]
    names = [f[0] for f in data]
    # The phase calibrator visited three times is one source.
    assert len(names) == len(set(names)) == len(set(zip(sched["name"], sched["ra_deg"])))
    assert all(len(n) <= vla.MAX_NAME for n in names)
    for f in data:
        event, kind = f[1].split(",")
        assert event == "S250101a"
        assert f[9] == ("" if kind == "target" else vla.CALIBRATOR_FLAG)
    assert "UNVERIFIED" in text
    scan_rows = [ln for ln in text.splitlines() if re.match(r"#\s+\d+ ", ln)]
    assert len(scan_rows) == len(sched)
    assert [r.split()[3] for r in scan_rows] == list(sched["kind"])


def test_sct_long_and_clashing_names_stay_unique():
    sched = make_schedule([(10, 10), (20, 20), (30, 30)])
    sched["name"] = ["NGC4993;galaxy-with-a-long-name", "NGC4993;galaxy-with-a-long-name", "a b"]
    names = [ln.split(";")[0] for ln in sct_data_lines(vla.render(sched))]
    assert len(set(names)) == 3 and all(len(n) <= vla.MAX_NAME for n in names)
    assert all(re.fullmatch(r"[A-Za-z0-9_+\-.]+", n) for n in names)


@pytest.mark.parametrize(
    "ra, dec, ra_text, dec_text",
    [
        (359.99999999, -1e-9, "00:00:00.000", "+00:00:00.00"),
        (15 - 1e-9, 89.999999999, "01:00:00.000", "+90:00:00.00"),
        (0.0, -0.5, "00:00:00.000", "-00:30:00.00"),
    ],
)
def test_sct_rounding_carries(ra, dec, ra_text, dec_text):
    fields = sct_data_lines(vla.render(make_schedule([(ra, dec)])))[0].split(";")
    assert (fields[4], fields[5]) == (ra_text, dec_text)


# --- MeerKAT astrokat -----------------------------------------------------------------------

EXAMPLE_KEYS = {
    "instrument": {"band", "product", "integration_time"},
    "horizon": None,
    "durations": {"obs_duration", "start_time"},
    "observation_loop": None,
}


def parse_target_line(line):
    """``name=..., radec=..., tags=..., duration=...`` into a dict."""
    return dict(part.split("=", 1) for part in line.split(", "))


def test_astrokat_keys_match_the_example():
    doc = yaml.safe_load(meerkat.render_obsfile(example_schedule("meerkat")))
    assert set(doc) == set(EXAMPLE_KEYS)
    for key, sub in EXAMPLE_KEYS.items():
        if sub:
            assert set(doc[key]) == sub
    assert set(doc["observation_loop"][0]) == {"LST", "target_list"}
    assert re.fullmatch(r"\d+\.\d\d-\d+\.\d\d", doc["observation_loop"][0]["LST"])
    example = EXAMPLES / "meerkat_astrokat_obs.yaml"
    if example.exists():  # the reference example itself, when the shared tree is there
        ref = yaml.safe_load(example.read_text())
        assert set(ref) == set(doc)
        assert all(set(ref[k]) == set(doc[k]) for k in ("instrument", "durations"))


def test_astrokat_durations_and_cadence():
    sched = example_schedule("meerkat")
    doc = yaml.safe_load(meerkat.render_obsfile(sched))
    # Total = first slew + first start to last stop (exposures + slews here), and astrokat's margin:
    # its 45 s first slew, 3 s initialisation and per-scan slew overheads.
    margin = meerkat.astrokat_margin(sched)
    assert margin >= 45 + 3 + 4 * len(sched)
    assert doc["durations"]["obs_duration"] == math.ceil(sum(sched["exposure_s"]) + sum(sched["slew_s"]) + margin)
    lines = [parse_target_line(t) for t in doc["observation_loop"][0]["target_list"]]
    assert len(lines) == len(sched) and "cadence" not in "".join(map(str, lines))
    sched.meta["cadence_s"] = 1200
    lines = [parse_target_line(t) for t in yaml.safe_load(meerkat.render_obsfile(sched))["observation_loop"][0]["target_list"]]
    gaincal = [t for t in lines if t["tags"] == "gaincal"]
    assert len(gaincal) == 1 and float(gaincal[0]["cadence"]) == 1200
    assert all("cadence" not in t for t in lines if t["tags"] != "gaincal")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(ras, decs, kinds_, exposures), min_size=1, max_size=10))
def test_astrokat_target_lines_and_catalogue_round_trip(rows):
    sched = make_schedule([r[:2] for r in rows], [r[2] for r in rows], [r[3] for r in rows], "meerkat", "L")
    doc = yaml.safe_load(meerkat.render_obsfile(sched))
    tags = {"target": "target", "phase": "gaincal", "flux": "bpcal fluxcal delaycal", "bandpass": "bpcal delaycal"}
    lines = doc["observation_loop"][0]["target_list"]
    assert len(lines) == len(sched)
    for line, (ra, dec, kind, t) in zip(lines, rows):
        fields = parse_target_line(line)
        assert set(fields) == {"name", "radec", "tags", "duration"}
        ra_text, dec_text = fields["radec"].split()
        assert_sexagesimal(ra_text, dec_text, 3, 2)
        assert max(coord_error_arcsec(ra_text, dec_text, ra, dec)) <= TOL_ARCSEC
        assert fields["tags"] == tags[kind]
        assert t - 1e-9 <= float(fields["duration"]) < t + 0.1 + 1e-9  # rounded up to 0.1 s
    catalogue = [ln for ln in meerkat.render_catalogue(sched).splitlines() if not ln.startswith("#")]
    assert len(catalogue) == len(sched)  # all rows are distinct sources here
    n_targets = 0
    for line, (ra, dec, kind, _) in zip(catalogue, rows):
        name, tag, ra_text, dec_text = (f.strip() for f in line.split(","))
        assert tag.split() == ["radec"] + tags[kind].split()
        assert max(coord_error_arcsec(ra_text, dec_text, ra, dec)) <= TOL_ARCSEC
        n_targets += kind == "target"
    assert sum(ln.split(",")[1].split()[1] == "target" for ln in catalogue) == n_targets


def test_astrokat_writes_yaml_and_csv(tmp_path):
    out = export_schedule(example_schedule("meerkat"), "meerkat-astrokat", tmp_path / "plan.yaml")
    assert out == [tmp_path / "plan.yaml", tmp_path / "plan.csv"]
    catalogue = [ln for ln in out[1].read_text().splitlines() if not ln.startswith("#")]
    assert sum(" target" in ln for ln in catalogue) == 4  # one row per target
    assert len(catalogue) == 6  # 4 targets, flux and phase calibrators once each


# --- ATCA schedule --------------------------------------------------------------------------

SCH_KEYS = (
    "Source RA Dec Epoch CalCode ScanLength ScanType Pointing Observer Project Time TimeCode Date "
    "Averaging Environment PointingOffset1 PointingOffset2 TVChan Cmd CatVel FreqConfig Comment Wrap "
    "Freq-1 Freq-2 ChnBW-1 ChnBW-2 "
    + " ".join(f"Zoom{z}-{i}" for i in (1, 2) for z in range(1, 17))
).split()


def parse_sch(text):
    """Blocks of (key, value) pairs; asserts every $SCAN*V5 is closed by $SCANEND."""
    blocks, current = [], None
    for line in text.splitlines():
        if line == "$SCAN*V5":
            assert current is None, "unclosed block"
            current = []
        elif line == "$SCANEND":
            assert current is not None, "$SCANEND without $SCAN*V5"
            blocks.append(current)
            current = None
        elif line.strip():
            assert current is not None, f"line outside a block: {line!r}"
            key, value = line.split("=", 1)
            current.append((key, value))
    assert current is None
    return blocks


def replay(blocks):
    """Apply the only-changed-keys rule: each block updates the previous scan's values."""
    state, scans = {}, []
    for i, block in enumerate(blocks):
        for key, value in block:
            if i > 0 and key not in atca.ALWAYS:
                assert state[key] != value, f"block {i} repeats unchanged {key}"
            state[key] = value
        scans.append(dict(state))
    return scans


def test_sch_first_block_matches_the_example():
    blocks = parse_sch(atca.render(example_schedule("atca")))
    assert [k for k, _ in blocks[0]] == SCH_KEYS
    first = dict(blocks[0])
    assert first["ScanType"] == "Dwell" and first["Freq-1"] == first["Freq-2"] == "2100"
    example = EXAMPLES / "atca_example.sch"
    if example.exists():
        ref = parse_sch(example.read_text())
        assert [k for k, _ in ref[0]] == SCH_KEYS
        # The example's precision: RA hh:mm:ss.ss, Dec dd:mm:ss.s.
        ref0 = dict(ref[0])
        assert re.fullmatch(r"\d\d:\d\d:\d\d\.\d\d", ref0["RA"]) and re.fullmatch(r"-?\d\d:\d\d:\d\d\.\d", ref0["Dec"])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(ras, decs, kinds_, exposures), min_size=1, max_size=12))
def test_sch_replay_reconstructs_every_scan(rows):
    sched = make_schedule(
        [r[:2] for r in rows], [r[2] for r in rows], [r[3] for r in rows], "atca", "16cm", frequency_mhz=2100
    )
    blocks = parse_sch(atca.render(sched))
    assert len(blocks) == len(rows)
    assert all(k in SCH_KEYS for b in blocks for k, _ in b)
    for scan, (ra, dec, kind, t) in zip(replay(blocks), rows):
        assert_sexagesimal(scan["RA"], scan["Dec"], 2, 1)
        # 0.005 s of RA is 0.075 arcsec of coordinate; 0.05 arcsec in Dec: inside 0.1 arcsec.
        assert max(coord_error_arcsec(scan["RA"], scan["Dec"], ra, dec)) <= TOL_ARCSEC
        h, m, s = map(int, scan["ScanLength"].split(":"))
        assert h * 3600 + m * 60 + s == math.ceil(t - 1e-6) and m < 60 and s < 60
        assert scan["CalCode"] == ("" if kind == "target" else "C")
        assert scan["ScanType"] == "Dwell" and len(scan["Source"]) <= atca.MAX_NAME
    assert len({s["Source"] for s in replay(blocks)}) == len(rows)


def test_sch_needs_a_frequency():
    sched = make_schedule([(10, -30)], telescope="atca", band="20cm")
    with pytest.raises(PisoError, match="frequency"):
        atca.render(sched)
    sched.meta["frequency_mhz"] = [5500, 9000]
    assert dict(parse_sch(atca.render(sched))[0])["Freq-2"] == "9000"


# --- ATCA mosaic ----------------------------------------------------------------------------


def parse_mos(text):
    """Reference (ra, dec) from the header and (dra, ddec, n, name) per line."""
    ref = re.search(r"Reference position: (\S+) (\S+) \(J2000\)", text)
    ra0, dec0 = Angle(ref[1], unit=u.hourangle).deg, Angle(ref[2], unit=u.deg).deg
    rows = []
    for line in text.splitlines():
        if line.startswith("#") or not line.strip():
            continue
        dra, ddec, n, name = line.split()
        assert name.startswith("$")
        rows.append((float(dra), float(ddec), int(n), name[1:]))
    return (ra0, dec0), rows


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(ras, decs, kinds_, exposures), min_size=1, max_size=12))
def test_mos_offsets_reconstruct_targets(rows):
    kinds = [r[2] for r in rows]
    if "target" not in kinds:
        kinds[0] = "target"
    sched = make_schedule([r[:2] for r in rows], kinds, [r[3] for r in rows], "atca", "16cm")
    (ra0, dec0), mos = parse_mos(atca_mosaic.render(sched))
    targets = [(r[0], r[1], r[3]) for r, k in zip(rows, kinds) if k == "target"]
    after_cal = [i == 0 or kinds[i - 1] != "target" for i, k in enumerate(kinds) if k == "target"]
    assert len(mos) == len(targets)
    model = get_telescope("atca").slew_model()
    prev = None
    for i, ((dra, ddec, n, name), (ra, dec, t)) in enumerate(zip(mos, targets)):
        # A coordinate offset: RA = RA_ref + d(RA), no cos(dec).
        assert abs(((ra0 + dra) - ra + 180) % 360 - 180) * 3600 <= TOL_ARCSEC
        assert abs(dec0 + ddec - dec) * 3600 <= TOL_ARCSEC
        # cycles cover the time on source and the drive from the previous field (no times here:
        # the separation on both axes, ATCA rates and acceleration)
        # (after a calibrator scan: the plan's slew from it, none in this schedule)
        sep = 0.0 if after_cal[i] else great_circle_deg(prev[0], prev[1], ra, dec)
        drive = 0.0 if after_cal[i] else model.move_time(sep, sep)
        assert n == max(1, math.ceil((t + drive) / 10 - 1e-9))
        assert 1 <= len(name) <= 9 and name.endswith(f"_{i + 1}")  # NAME_n, as MIRIAD uvsplit wants
        prev = (ra, dec)
    assert len({m[3] for m in mos}) == len(mos)
    assert len({m[3].rsplit("_", 1)[0] for m in mos}) == 1
    assert mos[0][:2] == (0.0, 0.0)


def test_mos_wraps_ra_across_zero_and_uses_cycle_time():
    sched = make_schedule([(359.99, 10.0), (0.01, 10.0)], telescope="atca", band="16cm", cycle_time_s=20)
    sched["exposure_s"] = [600, 601]
    _, mos = parse_mos(atca_mosaic.render(sched))
    assert mos[1][0] == pytest.approx(0.02, abs=1e-6)
    drive = get_telescope("atca").slew_model().move_time(0.02 * np.cos(np.radians(10)), 0.02 * np.cos(np.radians(10)))
    assert [m[2] for m in mos] == [30, math.ceil((601 + drive) / 20)]


@pytest.mark.parametrize("name", ["S250101A.mos", "plan.MOS", "plan.txt", "plan"])
def test_mos_rejects_bad_file_names(tmp_path, name):
    with pytest.raises(PisoError, match="lowercase"):
        export_schedule(example_schedule("atca"), "atca-mosaic", tmp_path / name)
    assert list(tmp_path.iterdir()) == []


def test_mos_field_limit():
    sched = make_schedule([(10 + i * 1e-3, -30) for i in range(2049)], telescope="atca", band="16cm")
    with pytest.raises(PisoError, match="2048"):
        atca_mosaic.render(sched)
    atca_mosaic.render(sched[:2048])


# --- plain tables ---------------------------------------------------------------------------


def test_json_csv_ecsv_round_trip(tmp_path):
    sched = example_schedule("vla")
    out = export_schedule(sched, "json", tmp_path / "plan.json")
    doc = json.loads(out[0].read_text())
    assert doc["summary"] == dict(sched.meta)
    assert len(doc["pointings"]) == len(sched)
    assert [p["name"] for p in doc["pointings"]] == list(sched["name"])
    assert [p["ra_deg"] for p in doc["pointings"]] == list(sched["ra_deg"])

    back = Table.read(export_schedule(sched, "csv", tmp_path / "plan.csv")[0], format="ascii.csv")
    assert back.colnames == sched.colnames and list(back["name"]) == list(sched["name"])
    np.testing.assert_array_equal(back["dec_deg"], sched["dec_deg"])

    back = Table.read(export_schedule(sched, "ecsv", tmp_path / "plan.ecsv")[0], format="ascii.ecsv")
    assert back["ra_deg"].unit == u.deg and back["exposure_s"].unit == u.s
    np.testing.assert_array_equal(back["ra_deg"], sched["ra_deg"])
    assert back.meta["event"] == "S250101a"
    assert sched["ra_deg"].unit is None  # the input is not changed


def test_json_has_no_nan():
    sched = example_schedule("ugmrt", scheduled=False)
    sched["probability"][0] = np.nan
    doc = json.loads(tables.render_json(sched))
    assert doc["pointings"][0]["probability"] is None


# --- writing --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "fmt, telescope, name",
    [
        ("vla-opt", "vla", "plan.txt"),
        ("meerkat-astrokat", "meerkat", "plan.yaml"),
        ("atca-sched", "atca", "plan.sch"),
        ("atca-mosaic", "atca", "plan.mos"),
        ("csv", "ugmrt", "plan.csv"),
        ("json", "vla", "plan.json"),
        ("ecsv", "vla", "plan.ecsv"),
    ],
)
def test_no_overwrite_without_force_and_no_temp_files(tmp_path, fmt, telescope, name):
    sched = example_schedule(telescope)
    out = export_schedule(sched, fmt, tmp_path / name)
    assert sorted(tmp_path.iterdir()) == sorted(out)  # nothing else, no temp files
    before = {p: p.read_text() for p in out}
    for p in out:
        p.write_text("old")
    with pytest.raises(PisoError, match="exists; use --force to overwrite"):
        export_schedule(sched, fmt, tmp_path / name)
    assert all(p.read_text() == "old" for p in out)
    assert export_schedule(sched, fmt, tmp_path / name, force=True) == out
    assert {p: p.read_text() for p in out} == before
    assert sorted(tmp_path.iterdir()) == sorted(out)


def test_refusal_writes_nothing(tmp_path):
    (tmp_path / "plan.csv").write_text("old")  # the catalogue astrokat would write beside
    with pytest.raises(PisoError, match="plan.csv exists"):
        export_schedule(example_schedule("meerkat"), "meerkat-astrokat", tmp_path / "plan.yaml")
    assert [p.name for p in tmp_path.iterdir()] == ["plan.csv"]


def test_failed_write_leaves_old_file_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "plan.sch"
    path.write_text("old")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        export_schedule(example_schedule("atca"), "atca-sched", path, force=True)
    assert path.read_text() == "old" and list(tmp_path.iterdir()) == [path]


def test_message_names_the_path_as_given(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("plan.txt").write_text("x")
    with pytest.raises(PisoError, match=r"^plan\.txt exists; use --force to overwrite$"):
        export_schedule(example_schedule("vla"), "vla-opt", "plan.txt")


def test_unknown_format_lists_formats(tmp_path):
    with pytest.raises(PisoError) as err:
        export_schedule(example_schedule(), "vla-sb", tmp_path / "x")
    assert all(f in str(err.value) for f in FORMATS)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "fmt, sched, match",
    [
        ("vla-opt", example_schedule("meerkat"), "meerkat"),
        ("atca-sched", example_schedule("vla"), "vla"),
        ("csv", example_schedule()[["name", "ra_deg"]], "kind"),
        ("json", example_schedule()[:0], "no scans"),
    ],
)
def test_bad_schedules_are_user_errors(tmp_path, fmt, sched, match):
    with pytest.raises(PisoError, match=match):
        export_schedule(sched, fmt, tmp_path / "out")


def test_unscheduled_plan_exports_everywhere(tmp_path):
    for fmt, telescope, name in [
        ("vla-opt", "vla", "a.txt"), ("meerkat-astrokat", "meerkat", "b.yaml"),
        ("atca-sched", "atca", "c.sch"), ("atca-mosaic", "atca", "d.mos"),
    ]:  # fmt: skip
        sched = example_schedule(telescope, scheduled=False)
        del sched.meta["start_utc"]
        export_schedule(sched, fmt, tmp_path / name)
    doc = yaml.safe_load((tmp_path / "b.yaml").read_text())
    assert doc["observation_loop"][0]["LST"] == "0-23.99"
    assert "start_time" not in doc["durations"]


# --- one run, distinct outputs; event names -------------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["--export", "meerkat-astrokat", "x.yaml", "--export", "csv", "x.csv"],  # the katpoint CSV is x.csv
    ["--export", "csv", "a.csv", "--export", "json", "a.csv"],
    ["--export", "atca-mosaic", "m.mos", "--export", "atca-sched", "m.sch"],  # the mosaic's .sch
    ["-o", "p.ecsv", "--export", "ecsv", "p.ecsv"],
])
def test_outputs_on_one_path_are_refused_before_anything_runs(tmp_path, monkeypatch, capsys, argv):
    from piso.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["plan", "--example", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("piso: error: ") and "would both write" in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name,objid,want", [
    ("S230518hbayestar.multiorder.fits", "G407378", "S230518h"),
    ("MS181101ab_bayestar.multiorder.fits", "", "MS181101ab"),
    ("S190425z_2_LALInference.fits.gz", "", "S190425z"),
    ("S200129m-3-Initial.fits.gz", "", "S200129m"),
    ("GW170817_skymap.fits.gz", "", "GW170817"),
    ("bayestar.fits.gz", "S240422ed", "S240422ed"),
    ("bayestar.fits.gz", "G407378", "G407378"),
    ("my_map.fits", "", "my_map"),
])
def test_event_name_is_the_superevent(name, objid, want):
    from piso.export import event_name

    assert event_name(name, {"objid": objid}) == want


def test_ranked_plan_targets_get_their_own_names():
    from piso.export import distinct_names, render_schedule

    sched = example_schedule("vla")
    sched.meta["method"] = "ranked"
    text = render_schedule(sched, "csv", Path("r.csv"))[Path("r.csv")]
    assert "R001" in text and "P001" not in text and "J1311-2216" in text
    assert list(distinct_names(example_schedule("vla"))["name"])[2] == "R001"
