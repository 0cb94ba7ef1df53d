"""Telescope profiles: shipped data, user files, and errors."""

import importlib

import astropy.units as u
import numpy as np
import pytest

from piso.errors import PisoError
from piso.telescopes import Band, Telescope, get_telescope, list_telescopes

NAMES = ["atca", "meerkat", "ugmrt", "vla"]


def test_list_telescopes():
    assert list_telescopes() == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_shipped_profiles_load_with_units(name):
    tel = get_telescope(name.upper())
    assert isinstance(tel, Telescope)
    assert tel.name == name
    assert tel.az_max - tel.az_min >= 360 * u.deg
    assert tel.az_rate.unit.is_equivalent(u.deg / u.s)
    assert tel.az_accel.unit.is_equivalent(u.deg / u.s**2)
    assert tel.settle_time.unit.is_equivalent(u.s)
    assert 0 * u.deg < tel.elevation_limit < 30 * u.deg
    for band in tel.bands.values():
        assert band.low <= band.frequency <= band.high
        assert band.beam_model in {"vla", "ugmrt", "atca", "meerkat"}
    # Every numeric site and motion field carries a source tag.
    for key in ("latitude", "longitude", "elevation_limit", "az_min", "az_rate", "el_rate",
                "az_accel", "el_accel", "settle_time", "sun_avoidance"):
        assert key in tel.sources, key
    for field in tel.unverified:
        if not field.startswith("bands."):
            assert field in tel.sources


def test_vla_profile_matches_facts():
    vla = get_telescope("vla")
    assert vla.location.lat.deg == pytest.approx(34.078749)
    assert vla.location.lon.deg == pytest.approx(-107.617728)
    assert vla.location.height.to_value(u.m) == pytest.approx(2124, abs=0.01)
    assert vla.n_antennas == 27 and vla.dish_diameter == 25 * u.m
    assert vla.elevation_limit == 8 * u.deg
    assert vla.dec_min == -40 * u.deg
    assert vla.az_range == (-85 * u.deg, 445 * u.deg)
    assert vla.az_rate.to_value(u.deg / u.min) == pytest.approx(40)
    assert vla.el_rate.to_value(u.deg / u.min) == pytest.approx(20)
    assert vla.az_accel.to_value(u.deg / u.s**2) == pytest.approx(2.2)
    assert vla.settle_time == 6 * u.s
    assert list(vla.bands) == ["L", "S", "C", "X", "Ku", "K", "Ka", "Q"]
    # The S-band rms figure is an estimate and is flagged as one.
    assert "bands.S.rms_sqrt_time" in vla.unverified
    assert "az_rate" not in vla.unverified


def test_meerkat_and_atca_unverified_fields():
    mk = get_telescope("meerkat")
    assert mk.elevation_limit == 20 * u.deg and mk.hardware_elevation_limit == 15 * u.deg
    assert mk.dec_max == 33 * u.deg
    assert {"hardware_elevation_limit", "az_min", "az_max"} <= set(mk.unverified)
    atca = get_telescope("atca")
    assert atca.az_accel.to_value(u.deg / u.min**2) == pytest.approx(800)
    assert atca.az_range == (-150 * u.deg, 330 * u.deg)
    ugmrt = get_telescope("ugmrt")
    # "full speed in >= 3 s"
    assert (ugmrt.az_rate / ugmrt.az_accel).to_value(u.s) == pytest.approx(3, rel=1e-3)


def test_paper_vla_setting_recovered():
    """The VLA S band carries the paper's 20 µJy in 240 s (FACTS 1.3's thermal [E] figure is 16.8)."""
    s = get_telescope("vla").band("S")
    assert s.rms(240 * u.s).to_value(u.uJy) == pytest.approx(20.0, abs=1e-3)
    assert s.time_to_rms(20 * u.uJy).to_value(u.s) == pytest.approx(240, rel=1e-5)
    assert "16.8" in s.sources["rms_sqrt_time"] and "bands.S.rms_sqrt_time" in get_telescope("vla").unverified
    t = np.array([60.0, 600.0]) * u.s
    assert np.allclose(s.time_to_rms(s.rms(t)), t)


def test_atca_bands_as_users_name_them():
    """16cm, 4cm (5500/9000), 15mm, 7mm, 3mm with their CABB set-ups; C and X single-frequency."""
    atca = get_telescope("atca")
    assert atca.band("4cm").setup_mhz == (5500.0, 9000.0)
    assert atca.band("16cm").setup_mhz == (2100.0, 2100.0)
    for name in ("15mm", "7mm", "3mm"):
        lo, hi = atca.band(name).low.to_value(u.MHz), atca.band(name).high.to_value(u.MHz)
        assert all(lo <= f <= hi for f in atca.band(name).setup_mhz)
    assert atca.band("C").setup_mhz == (5500.0, 5500.0)


def test_band_lookup_and_errors():
    vla = get_telescope("vla")
    assert vla.band("ku") is vla.bands["Ku"]
    with pytest.raises(PisoError, match="bands are: L, S, C"):
        vla.band("P")
    uhf = get_telescope("meerkat").band("S")
    with pytest.raises(PisoError, match="no sensitivity"):
        uhf.rms(60 * u.s)
    with pytest.raises(PisoError, match="unknown telescope 'alma'"):
        get_telescope("alma")


def test_band_beam_resolves_lazily():
    try:
        beams = importlib.import_module("piso.beams")
    except ImportError:
        pytest.skip("piso.beams is not importable yet")
    for name in NAMES:
        for band in get_telescope(name).bands.values():
            beam = band.beam(cutoff=0.1)
            assert isinstance(beam, beams.PrimaryBeam), (name, band.name)


USER_TOML = """
name = "toy"
full_name = "Toy Array"
latitude = -30
longitude = "21.4 deg"
height = 1000
n_antennas = 4
dish_diameter = 12
elevation_limit = 15
az_min = -180
az_max = 270
az_rate = "3 deg/s"
el_rate = 1
az_accel = 1
el_accel = 1
settle_time = "2 s"

[sources]
az_rate = "[R] made up"

[bands.L]
frequency = "1400 MHz"
low = 1.0
high = 1.8
beam_model = "gaussian"
rms_sqrt_time = 300
"""


def test_user_toml_and_yaml(tmp_path):
    path = tmp_path / "toy.toml"
    path.write_text(USER_TOML)
    tel = get_telescope(path)
    assert tel.name == "toy"
    assert tel.location.lon.deg == pytest.approx(21.4)
    assert tel.band("L").frequency.to_value(u.GHz) == pytest.approx(1.4)
    assert tel.dec_min == -90 * u.deg and tel.sun_avoidance == 10 * u.deg
    assert tel.unverified == ("az_rate",)
    assert tel.slew_model().az_rate == 3.0
    assert get_telescope(tel) is tel

    import tomllib

    import yaml

    ypath = tmp_path / "toy.yaml"
    ypath.write_text(yaml.safe_dump(tomllib.loads(USER_TOML)))
    assert get_telescope(str(ypath)).band("L") == tel.band("L")


@pytest.mark.parametrize(
    "edit, field",
    [
        (("az_rate = \"3 deg/s\"\n", ""), "'az_rate'"),
        (("az_rate = \"3 deg/s\"", "az_rate = \"3 m\""), "'az_rate'"),
        (("az_rate = \"3 deg/s\"", "az_rate = -3"), "'az_rate'"),
        (("az_max = 270", "az_max = 100"), "'az_min'..'az_max'"),
        (("n_antennas = 4", "n_antennas = 2.5"), "'n_antennas'"),
        (("low = 1.0", "low = 1.5"), "band 'L'"),
        (("beam_model = \"gaussian\"\n", ""), "'beam_model'"),
        (("[bands.L]", "[bands.L]\nfrequency = 1.4\n"), "cannot parse"),
    ],
)
def test_bad_toml_raises_one_line_pisoerror(tmp_path, edit, field):
    path = tmp_path / "bad.toml"
    path.write_text(USER_TOML.replace(*edit))
    with pytest.raises(PisoError) as err:
        get_telescope(path)
    msg = str(err.value)
    assert "\n" not in msg
    assert str(path) in msg and field in msg


def test_missing_file_and_no_bands(tmp_path):
    with pytest.raises(PisoError, match="unknown telescope"):
        get_telescope(tmp_path / "nope.toml")
    path = tmp_path / "nobands.toml"
    path.write_text(USER_TOML.split("[sources]")[0])
    with pytest.raises(PisoError, match="'bands'"):
        get_telescope(path)


def test_band_is_frozen_dataclass():
    band = get_telescope("vla").band("S")
    assert isinstance(band, Band)
    with pytest.raises(AttributeError):
        band.name = "X"
