"""Tests of piso.beams against the reference figures in FACTS.md and the paper.

Expected numbers come from FACTS.md (§1.2, §2.2, §3.2, §4.2), the PISO paper
(footnote: VLA 3 GHz beam to the 10 % point, 11' radius) and the coefficient
CSVs, read here independently of piso's own loader.
"""

import csv
import math
from importlib import resources
from pathlib import Path

import astropy.units as u
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from piso.beams import (
    BEAM_MODELS,
    CosineTaperBeam,
    GaussianBeam,
    InversePolynomialBeam,
    PolynomialBeam,
    PrimaryBeam,
    TabulatedBeam,
    get_beam,
    parse_beam_spec,
)
from piso.errors import PisoError

CSV_NAMES = (
    "vla_perley2016_pb_coeffs.csv",
    "ugmrt_pb_coeffs.csv",
    "atca_miriad_pb_coeffs.csv",
    "meerkat_katbeam_2020_fwhm_squint.csv",
)
REFERENCE_BEAMS = Path(__file__).resolve().parents[3].parent / "shared" / "reference" / "telescopes" / "beams"


def csv_rows(name):
    """Rows of a packaged CSV, read with the csv module (not piso's loader)."""
    text = resources.files("piso").joinpath("data/beams/" + name).read_text()
    return list(csv.DictReader(line for line in text.splitlines() if not line.startswith("#")))


def vla_entries():
    return {float(r["freq_MHz"]): tuple(float(r[k]) for k in "abcd")
            for r in csv_rows("vla_perley2016_pb_coeffs.csv")}


def casa_nearest(freq_mhz):
    """CASA nearestVPArray, written differently: nearest key, exact ties to the higher key."""
    return min(vla_entries(), key=lambda k: (abs(freq_mhz - k), -k))


# --------------------------------------------------------------------------- package data


def test_package_data_present_and_complete():
    assert len(vla_entries()) == 235
    readme = resources.files("piso").joinpath("data/beams/README.md").read_text()
    for name in CSV_NAMES:
        assert name in readme


@pytest.mark.parametrize("name", CSV_NAMES)
def test_package_data_is_byte_copy_of_reference(name):
    reference = REFERENCE_BEAMS / name
    if not reference.is_file():
        pytest.skip(f"reference table not found at {reference}")
    packaged = resources.files("piso").joinpath("data/beams/" + name).read_bytes()
    assert packaged == reference.read_bytes()


# --------------------------------------------------------------------------- VLA


def test_vla_3ghz_matches_paper_and_facts():
    beam = get_beam("vla", 3 * u.GHz)
    assert beam.name == "VLA Perley 2016 (3052 MHz entry)"
    # FACTS §1.2: FWHM 14.0' at S band (2948/3052 entries; 3052 alone is 13.9').
    assert beam.fwhm.to_value(u.arcmin) == pytest.approx(14.0, abs=0.15)
    # Paper footnote: "VLA 3 GHz primary beam up to the 10% power point (11' radius)".
    assert 11.0 <= beam.cut_radius.to_value(u.arcmin) < 12.0
    assert beam.cut_radius.unit == u.arcmin and beam.fwhm.unit == u.arcmin


def test_paper_polynomial_is_the_3564_entry():
    # FACTS §1.2: the paper's b(alpha) is the 3564 MHz entry (a, b, c) = (-1.505, 8.37, -1.75).
    paper = (-1.505, 8.37, -1.75, 0.0)
    assert vla_entries()[3564.0] == paper
    assert PolynomialBeam.vla(3564 * u.MHz).coefficients == paper
    # The entry serves (3436+3564)/2 = 3500 (tie -> 3564) up to below (3564+3692)/2 = 3628.
    assert PolynomialBeam.vla(3500 * u.MHz).coefficients == paper
    assert PolynomialBeam.vla(3627.9 * u.MHz).coefficients == paper
    assert PolynomialBeam.vla(3628 * u.MHz).coefficients != paper
    # With alpha = r' x nu_GHz at 3 GHz: FWHM 13.7'; at r = 7' it gives 0.484 against 0.501.
    # FACTS labels 0.501 (and "<= 0.017 below for r <= 10'") as the 3052 entry; the numbers are
    # those of the 2948 entry. The 3052 entry gives 0.495 (0.013 at most above the paper's).
    at3 = PolynomialBeam(paper, 3 * u.GHz)
    assert at3.fwhm.to_value(u.arcmin) == pytest.approx(13.7, abs=0.05)
    assert float(at3.response(7 * u.arcmin)) == pytest.approx(0.484, abs=1e-3)
    s2948 = PolynomialBeam(vla_entries()[2948.0], 3 * u.GHz)
    assert float(s2948.response(7 * u.arcmin)) == pytest.approx(0.501, abs=1e-3)
    r = np.linspace(0, 10, 1001)
    assert np.max(s2948.response_arcmin(r) - at3.response_arcmin(r)) == pytest.approx(0.017, abs=1e-3)
    assert float(get_beam("vla", 3 * u.GHz).response(7 * u.arcmin)) == pytest.approx(0.495, abs=1e-3)
    assert 11.0 <= at3.cut_radius.to_value(u.arcmin) < 12.0


@pytest.mark.parametrize("entry_mhz", [1488, 2948, 5948, 9948, 14948, 21948, 31948, 43948])
def test_vla_band_centre_entries_fwhm_nu(entry_mhz):
    # FACTS §1.2 band-centre entries: FWHM x nu in 41.8-42.8 arcmin GHz from L to Q.
    beam = PolynomialBeam.vla(entry_mhz * u.MHz)
    assert beam.table_frequency.to_value(u.MHz) == entry_mhz
    assert 41.8 <= beam.fwhm.to_value(u.arcmin) * entry_mhz / 1e3 <= 42.8


@pytest.mark.parametrize("nu_ghz", [1.5, 3, 6, 10, 15, 22, 33, 45])
def test_vla_fwhm_nu_at_band_centres(nu_ghz):
    # CASA's tie rule sends 3.000 GHz to 3052 MHz, whose FWHM x nu is 41.72 (FACTS lists 2948, 42.05),
    # so the band is widened to 41.7 here.
    beam = get_beam("vla", nu_ghz * u.GHz)
    assert 41.7 <= beam.fwhm.to_value(u.arcmin) * nu_ghz <= 42.8


def test_vla_all_entries_fwhm_nu_range():
    # FACTS §1.2: across all 235 entries FWHM x nu lies in 40.7-52.9 (P band at the top).
    values = [PolynomialBeam.vla(f * u.MHz, cutoff=0.2).fwhm.to_value(u.arcmin) * f / 1e3
              for f in vla_entries()]
    assert 40.65 <= min(values) and max(values) <= 52.95


@pytest.mark.parametrize(("freq_mhz", "entry"), [
    (3000, 3052), (6000, 6052), (10000, 10052), (2948, 2948), (2999.9, 2948),
    (100, 232), (50000, 43948), (1500, 1488),
])
def test_vla_nearest_entry_examples(freq_mhz, entry):
    assert casa_nearest(freq_mhz) == entry
    beam = PolynomialBeam.vla(freq_mhz * u.MHz)
    assert beam.table_frequency.to_value(u.MHz) == entry
    assert beam.coefficients == vla_entries()[entry]


@settings(max_examples=80, deadline=None)
@given(st.one_of(st.floats(200, 50000), st.sampled_from(sorted(vla_entries())),
                 st.integers(0, 233).map(lambda i: sum(sorted(vla_entries())[i:i + 2]) / 2)))
def test_vla_nearest_entry_matches_casa(freq_mhz):
    entry = casa_nearest(freq_mhz)
    cutoff = 0.2 if entry < 500 else 0.1  # some P-band fits turn up above 10 %
    beam = PolynomialBeam.vla(freq_mhz * u.MHz, cutoff=cutoff)
    assert beam.table_frequency.to_value(u.MHz) == entry
    assert beam.coefficients == vla_entries()[entry]


def test_vla_duplicate_key_10052_follows_casa():
    # FACTS §1.2: the second 10052 assignment (-1.401, 7.12, -1.31) overwrites the first.
    assert PolynomialBeam.vla(10052 * u.MHz).coefficients == (-1.401, 7.12, -1.31, 0.0)
    assert PolynomialBeam.vla(37820 * u.MHz).table_frequency.to_value(u.MHz) == 37820


def test_vla_p_band_fit_that_turns_up_needs_higher_cutoff():
    # The 344 MHz fit has a minimum near 13.6 % power and rises beyond it.
    with pytest.raises(PisoError, match="344 MHz.*cutoff of at least 0.137"):
        get_beam("vla", 344 * u.MHz)
    beam = get_beam("vla", 344 * u.MHz, cutoff=0.2)
    r = np.linspace(0, 400, 4001)
    assert np.all(np.diff(beam.response_arcmin(r)) <= 0)
    # FACTS: FWHM 149.9' with nu = 0.35 GHz, i.e. FWHM x nu = 52.5 arcmin GHz.
    assert beam.fwhm.to_value(u.arcmin) * 0.344 == pytest.approx(52.5, abs=0.1)


# --------------------------------------------------------------------------- uGMRT


@pytest.mark.parametrize("row", [r for r in csv_rows("ugmrt_pb_coeffs.csv") if r["source"] == "2022"],
                         ids=lambda r: r["band"])
def test_ugmrt_bands(row):
    ref_ghz = float(row["ref_MHz"]) / 1e3
    beam = get_beam("ugmrt", ref_ghz * u.GHz)
    assert row["band"] in beam.name
    # The CSV holds full values (a = -3.263e-3); PolynomialBeam takes Perley units (a = -3.263).
    expected = (float(row["a"]) * 1e3, float(row["b"]) * 1e7, float(row["c"]) * 1e10, float(row["d"]) * 1e13)
    assert beam.coefficients == pytest.approx(expected, rel=1e-12)
    fwhm_nu = beam.fwhm.to_value(u.arcmin) * ref_ghz
    assert 28 <= fwhm_nu <= 32  # FACTS §0 / §4.2
    assert fwhm_nu == pytest.approx(float(row["fwhm_computed_arcminGHz"]), abs=0.01)


@pytest.mark.parametrize(("freq_mhz", "band", "fwhm"), [(187.5, "B2", 155), (375, "B3", 79), (700, "B4", 40),
                                                       (1250, "B5", 25.3)])
def test_ugmrt_fwhm_at_reference(freq_mhz, band, fwhm):
    beam = PolynomialBeam.ugmrt(freq_mhz * u.MHz)
    assert band in beam.name
    assert beam.fwhm.to_value(u.arcmin) == pytest.approx(fwhm, rel=0.01)  # FACTS §4.2


def test_ugmrt_gap_takes_nearest_band():
    assert "B4" in PolynomialBeam.ugmrt(900 * u.MHz).name
    assert "B5" in PolynomialBeam.ugmrt(1000 * u.MHz).name


# --------------------------------------------------------------------------- ATCA


ATCA_16CM = [r for r in csv_rows("atca_miriad_pb_coeffs.csv") if r["name"].startswith("ATCA_16cm")]


@pytest.mark.parametrize("row", ATCA_16CM, ids=lambda r: r["name"])
def test_atca_16cm_sub_bands(row):
    lo, hi = float(row["f_lo_GHz"]), float(row["f_hi_GHz"])
    centre = (lo + hi) / 2
    beam = get_beam("atca", centre * u.GHz)
    assert row["name"] in beam.name
    assert beam.model_cutoff == float(row["cutoff"]) == 0.06
    fwhm_nu = beam.fwhm.to_value(u.arcmin) * centre
    assert 47.9 <= fwhm_nu <= 51.5  # FACTS §3.2
    assert fwhm_nu == pytest.approx(float(row["fwhm_computed_arcminGHz"]), abs=0.01)


def test_atca_2p1ghz_fwhm():
    assert get_beam("atca", 2.1 * u.GHz).fwhm.to_value(u.arcmin) == pytest.approx(24.5, abs=0.05)  # FACTS §3.2


@pytest.mark.parametrize(("nu_ghz", "fwhm"), [(5.5, 8.9), (9.0, 5.7)])
def test_atca_4cm(nu_ghz, fwhm):
    assert get_beam("atca", nu_ghz * u.GHz).fwhm.to_value(u.arcmin) == pytest.approx(fwhm, abs=0.05)


def test_atca_miriad_cutoff_semantics():
    beam = get_beam("atca", 2.1 * u.GHz)
    r = np.linspace(0, 60, 60001)
    pb = beam.response_arcmin(r)
    inside = pb[pb > 0]
    # MIRIAD zeroes PB below its cutoff: the smallest non-zero value is at (about) 0.06.
    assert inside.min() == pytest.approx(0.06, abs=2e-4) and inside.min() >= 0.06 - 1e-12
    assert beam.radius_at(0.06).to_value(u.arcmin) > beam.cut_radius_arcmin
    with pytest.raises(PisoError, match="0.06"):
        get_beam("atca", 2.1 * u.GHz, cutoff=0.05)


# --------------------------------------------------------------------------- MeerKAT


def meerkat_mean_fwhm(model, freq_mhz):
    cols = ("Hx_fwhm_arcmin", "Hy_fwhm_arcmin", "Vx_fwhm_arcmin", "Vy_fwhm_arcmin")
    (row,) = [r for r in csv_rows("meerkat_katbeam_2020_fwhm_squint.csv")
              if r["model"] == model and float(r["freq_MHz"]) == freq_mhz]
    return sum(float(row[c]) for c in cols) / 4


@pytest.mark.parametrize(("freq_mhz", "fwhm", "tol"), [
    (1400, 61.2, 0.5), (1000, 88.6, 0.05), (900, 99.2, 0.05), (1600, 55.3, 0.05), (1284, 66.6, 0.1),
    (800, 108.6, 0.05), (2500, 39.5, 0.05),
])
def test_meerkat_katbeam_fwhm(freq_mhz, fwhm, tol):
    beam = get_beam("meerkat", freq_mhz * u.MHz)
    assert beam.fwhm.to_value(u.arcmin) == pytest.approx(fwhm, abs=tol)  # FACTS §2.2
    # katbeam's k = 1.18896 puts half power at rho = 0.5: the half-power width is the width parameter.
    assert beam.fwhm.to_value(u.arcmin) == pytest.approx(beam.width.to_value(u.arcmin), rel=1e-5)


def test_meerkat_katbeam_uses_mean_of_hv_xy():
    assert get_beam("meerkat", 1400 * u.MHz).width.to_value(u.arcmin) == pytest.approx(
        meerkat_mean_fwhm("MKAT-AA-L-JIM-2020", 1400), rel=1e-12)
    uhf = CosineTaperBeam.katbeam(1000 * u.MHz, band="UHF")
    assert uhf.width.to_value(u.arcmin) == pytest.approx(meerkat_mean_fwhm("MKAT-AA-UHF-JIM-2020", 1000), rel=1e-12)
    mid = (meerkat_mean_fwhm("MKAT-AA-L-JIM-2020", 1400) + meerkat_mean_fwhm("MKAT-AA-L-JIM-2020", 1450)) / 2
    assert get_beam("meerkat", 1425 * u.MHz).width.to_value(u.arcmin) == pytest.approx(mid, rel=1e-12)
    # Beyond the table (1650 MHz) the width scales as 1/nu.
    end = meerkat_mean_fwhm("MKAT-AA-L-JIM-2020", 1650)
    assert get_beam("meerkat", 1700 * u.MHz).width.to_value(u.arcmin) == pytest.approx(end * 1650 / 1700)


def test_meerkat_first_null_and_removable_singularity():
    beam = get_beam("meerkat", 1400 * u.MHz)
    fwhm = beam.width.to_value(u.arcmin)
    null = 1.5 / 1.18896 * fwhm  # FACTS: first null at 1.26 x FWHM
    assert null / fwhm == pytest.approx(1.26, abs=0.005)
    assert float(beam.response_arcmin(0.999 * null)) > 0
    assert float(beam.response_arcmin(null * (1 + 1e-9))) == 0
    assert np.all(beam.response_arcmin(np.linspace(null * 1.0001, 5 * null, 200)) == 0)
    # 1.18896 rho = 0.5: cos(pi/2)/0, whose limit is V = pi/4.
    r_sing = 0.5 / 1.18896 * fwhm
    assert float(beam.response_arcmin(r_sing)) == pytest.approx((math.pi / 4) ** 2, rel=1e-12)
    near = beam.response_arcmin(r_sing + np.array([-1e-7, 1e-7]))
    assert np.all(np.abs(near - (math.pi / 4) ** 2) < 1e-6)


def test_meerkat_mauch2020():
    at15 = get_beam("meerkat-mauch", 1.5 * u.GHz)
    assert at15.width.to_value(u.arcmin) == pytest.approx(57.5)
    assert at15.fwhm.to_value(u.arcmin) == pytest.approx(57.5, abs=0.01)
    beam = CosineTaperBeam.mauch2020(1.28 * u.GHz)
    assert beam.fwhm.to_value(u.arcmin) == pytest.approx(67.4, abs=0.05)  # FACTS §2.2
    # Between 1.1 and 1.5 GHz Mauch agrees with katbeam's mean to about 1'.
    for nu in (1.1, 1.3, 1.5):
        diff = get_beam("meerkat-mauch", nu * u.GHz).fwhm - get_beam("meerkat", nu * u.GHz).fwhm
        assert abs(diff.to_value(u.arcmin)) < 1.2


@pytest.mark.parametrize("freq", [400 * u.MHz, 4 * u.GHz])
def test_meerkat_outside_bands_raises(freq):
    with pytest.raises(PisoError, match="MeerKAT"):
        get_beam("meerkat", freq)


def test_meerkat_band_checks():
    with pytest.raises(PisoError, match="UHF, L, S"):
        CosineTaperBeam.katbeam(1.4 * u.GHz, band="X")
    with pytest.raises(PisoError, match="outside"):
        CosineTaperBeam.katbeam(2.0 * u.GHz, band="L")


# --------------------------------------------------------------------------- Gaussian


def test_gaussian_radius_formula():
    beam = GaussianBeam(14 * u.arcmin, 3 * u.GHz)
    assert beam.fwhm.to_value(u.arcmin) == pytest.approx(14)
    assert 2 * PrimaryBeam.radius_at(beam, 0.5).to_value(u.arcmin) == pytest.approx(14, abs=1e-8)
    # exp(-4 ln2 (r/F)^2) = 0.1  ->  r = F/2 sqrt(log2(10)).
    assert beam.cut_radius.to_value(u.arcmin) == pytest.approx(7 * math.sqrt(math.log2(10)), rel=1e-12)


# --------------------------------------------------------------------------- properties of every model


def beam_strategy():
    cutoffs = st.floats(0.07, 0.9)
    return st.one_of(
        st.builds(lambda f, c: PolynomialBeam.vla(f * u.GHz, c), st.floats(1.0, 50.0), cutoffs),
        st.builds(lambda f, c: PolynomialBeam.ugmrt(f * u.MHz, c), st.floats(120, 1500), cutoffs),
        st.builds(lambda f, c: InversePolynomialBeam.atca(f * u.GHz, c), st.floats(1.1, 110), cutoffs),
        st.builds(lambda f, c: CosineTaperBeam.katbeam(f * u.MHz, c), st.floats(544, 3500), cutoffs),
        st.builds(lambda f, c: CosineTaperBeam.mauch2020(f * u.GHz, c), st.floats(0.5, 3.5), cutoffs),
        st.builds(lambda w, c: GaussianBeam(w * u.arcmin, 3 * u.GHz, c), st.floats(0.1, 300), cutoffs),
    )


@settings(max_examples=150, deadline=None)
@given(beam_strategy(), st.lists(st.floats(0, 1, allow_nan=False), min_size=1, max_size=50))
def test_response_properties(beam, fractions):
    cut = beam.cut_radius_arcmin
    offsets = np.sort(np.array(fractions) * 3 * cut)
    pb = beam.response_arcmin(offsets)
    assert pb.shape == offsets.shape
    assert np.all((pb >= 0) & (pb <= 1))
    assert np.all(np.diff(pb) <= 1e-15)  # non-increasing, including past the cut
    assert float(beam.response_arcmin(0.0)) == 1.0
    assert np.array_equal(beam.response_arcmin(-offsets), pb)
    assert float(beam.response(beam.cut_radius)) == pytest.approx(beam.cutoff, abs=1e-7)
    # radius_at is accurate to 1e-6 arcmin: the level is crossed within +-1e-6'.
    assert float(beam.response_arcmin(cut - 1e-6)) > beam.cutoff > float(beam.response_arcmin(cut + 1e-6))
    half_width = beam.fwhm.to_value(u.arcmin) / 2
    assert (cut < half_width) if beam.cutoff > 0.5 else (cut >= half_width - 1e-9)
    assert beam.response(np.array([0.0, 1.0]) * u.deg).shape == (2,)


def test_response_hot_path_shapes_and_bad_values():
    beam = get_beam("vla", 3 * u.GHz)
    grid = np.linspace(0, 30, 12).reshape(3, 4)
    assert beam.response_arcmin(grid).shape == (3, 4)
    for model in ("vla", "atca", "meerkat", "ugmrt"):
        b = get_beam(model, 1.4 * u.GHz)
        with np.errstate(all="raise"):
            assert np.all(b.response_arcmin(np.array([np.inf, 1e300, np.nan])) == 0)
    assert isinstance(beam.cut_radius_arcmin, float)
    assert beam.cut_radius_arcmin == beam.cut_radius.to_value(u.arcmin)


# --------------------------------------------------------------------------- tabulated


def test_table_csv_interpolation(tmp_path):
    path = tmp_path / "beam.csv"
    path.write_text("# my beam\noffset_arcmin,response\n0,1\n5,0.5\n10,0.1\n15,0\n")
    beam = TabulatedBeam.from_file(path)
    assert beam.fwhm.to_value(u.arcmin) == pytest.approx(10)
    assert beam.cut_radius.to_value(u.arcmin) == pytest.approx(10)
    assert beam.radius_at(0.3).to_value(u.arcmin) == pytest.approx(7.5)
    assert beam.response_arcmin([2.5, 12.5, 20]) == pytest.approx([0.75, 0.05, 0.0])
    same = get_beam("table", 3 * u.GHz, path=path)
    assert same.cut_radius_arcmin == beam.cut_radius_arcmin
    assert parse_beam_spec(f"table:{path}", 3 * u.GHz).cut_radius_arcmin == beam.cut_radius_arcmin


def test_table_plateau_gives_smallest_radius(tmp_path):
    path = tmp_path / "beam.csv"
    path.write_text("0,1\n2,1\n4,0.5\n6,0.5\n8,0\n")
    beam = TabulatedBeam.from_file(path)
    assert beam.radius_at(0.5).to_value(u.arcmin) == pytest.approx(4)
    assert beam.radius_at(1.0).to_value(u.arcmin) == 0


def test_table_ecsv_with_units(tmp_path):
    from astropy.table import Table

    path = tmp_path / "beam.ecsv"
    Table({"offset": [0, 0.1, 0.2] * u.deg, "response": [1.0, 0.5, 0.0]}).write(path)
    beam = TabulatedBeam.from_file(path, frequency=1.4 * u.GHz)
    assert beam.fwhm.to_value(u.arcmin) == pytest.approx(12)


@pytest.mark.parametrize(("content", "problem"), [
    ("0,1\n5,0.6\n10,0.8\n20,0\n", "response must start at 1 on axis and decrease"),
    ("0,0.9\n5,0.5\n10,0\n", "response must start at 1 on axis and decrease"),
    ("1,1\n5,0.5\n10,0\n", "offsets must start at 0"),
    ("0,1\n5,0.5\n5,0.2\n10,0\n", "offsets must start at 0 and increase"),
    ("0,1\n5,0.5\nten,0\n", "line 3"),
    ("0,1\n", "at least two rows"),
    ("offset,response\n", "no data rows"),
    ("0,1\n5,0.5\n10,0.3\n", "table ends at response 0.3"),
    ("0,1\n5,0.5\n10,-0.1\n", "negative"),
])
def test_bad_table_files(tmp_path, content, problem):
    path = tmp_path / "beam.csv"
    path.write_text(content)
    with pytest.raises(PisoError) as info:
        TabulatedBeam.from_file(path)
    message = str(info.value)
    assert message.startswith(str(path)) and "beam.csv" in message
    assert problem in message and "\n" not in message


def test_missing_table_file(tmp_path):
    with pytest.raises(PisoError, match="no such file"):
        get_beam("table", 3 * u.GHz, path=tmp_path / "nope.csv")


# --------------------------------------------------------------------------- factory and parser


@pytest.mark.parametrize(("spec", "cls"), [
    ("vla", PolynomialBeam), ("VLA", PolynomialBeam), ("ugmrt", PolynomialBeam),
    ("atca", InversePolynomialBeam), ("meerkat", CosineTaperBeam), ("meerkat-mauch", CosineTaperBeam),
    ("gaussian:fwhm=14arcmin", GaussianBeam), ("gaussian:14arcmin", GaussianBeam),
])
def test_parse_beam_spec_models(spec, cls):
    beam = parse_beam_spec(spec, "1.4GHz")
    assert isinstance(beam, cls) and isinstance(beam, PrimaryBeam)
    assert beam.cutoff == 0.1
    assert beam.frequency.to_value(u.GHz) == pytest.approx(1.4)


def test_parse_beam_spec_options():
    beam = parse_beam_spec("gaussian: fwhm = 0.25deg , cutoff=0.2", 3 * u.GHz, cutoff=0.1)
    assert beam.fwhm.to_value(u.arcmin) == pytest.approx(15)
    assert beam.cutoff == 0.2
    # A bare number takes arcmin (piso.units.parse_quantity convention).
    assert parse_beam_spec("gaussian:fwhm=14", 3 * u.GHz).fwhm.to_value(u.arcmin) == 14
    assert parse_beam_spec("vla", 3 * u.GHz, cutoff=0.5).cut_radius_arcmin == pytest.approx(
        get_beam("vla", 3 * u.GHz).fwhm.to_value(u.arcmin) / 2)


@pytest.mark.parametrize(("call", "match"), [
    (lambda: get_beam("lofar", 3 * u.GHz), "choose one of: " + ", ".join(BEAM_MODELS)),
    (lambda: parse_beam_spec("lofar", 3 * u.GHz), "choose one of: vla, ugmrt, atca"),
    (lambda: get_beam("gaussian", 3 * u.GHz), "gaussian.*FWHM"),
    (lambda: parse_beam_spec("gaussian", 3 * u.GHz), "fwhm=14arcmin"),
    (lambda: parse_beam_spec("gaussian:fwhm=14Jy", 3 * u.GHz), "fwhm"),
    (lambda: parse_beam_spec("gaussian:width=14arcmin", 3 * u.GHz), "valid keys: fwhm, path, cutoff"),
    (lambda: parse_beam_spec("vla:fwhm=14arcmin", 3 * u.GHz), "only to 'gaussian'"),
    (lambda: parse_beam_spec("vla:cutoff=1.5", 3 * u.GHz), "cutoff"),
    (lambda: parse_beam_spec("table", 3 * u.GHz), "needs a file"),
    (lambda: get_beam("vla", 3.0), "no unit"),
    (lambda: get_beam("vla", "3 Jy"), "frequency"),
    (lambda: get_beam("vla", -3 * u.GHz), "positive"),
    (lambda: get_beam("vla", 3 * u.GHz, cutoff=0), "cutoff"),
    (lambda: get_beam("vla", 3 * u.GHz, cutoff=1.0), "below 1"),
    (lambda: GaussianBeam(-1 * u.arcmin, 3 * u.GHz), "positive angle"),
])
def test_bad_input_raises_piso_error(call, match):
    with pytest.raises(PisoError) as info:
        call()
    assert "\n" not in str(info.value)
    if match is not None:
        assert info.match(match)
