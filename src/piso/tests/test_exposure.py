"""The integration-time model against the radiometer equation."""

import astropy.units as u
import numpy as np
import pytest
from hypothesis import given, strategies as st

from piso.errors import PisoError
from piso.exposure import PAPER_LUMINOSITY, ExposureModel, luminosity_at, reference_time
from piso.telescopes import get_telescope


def test_paper_setup_from_sensitivity():
    """20 uJy in 240 s, 4 sigma at 200 Mpc gives back t_ref = 240 s (paper §5)."""
    rms_sqrt_t = 20 * u.uJy * np.sqrt(240 * u.s)
    lum = (4 * np.pi * (200 * u.Mpc) ** 2 * 4 * 20 * u.uJy).to(u.erg / u.s / u.Hz)
    model = ExposureModel.from_sensitivity(rms_sqrt_t, lum, snr=4)
    assert model.reference_time.to_value(u.s) == pytest.approx(240)
    assert model.limiting_luminosity(rms_sqrt_t, snr=4).to_value(lum.unit) == pytest.approx(lum.value)


@given(d=st.floats(1, 1000), b=st.floats(0.1, 1), t_ref=st.floats(1, 1e4), d_ref=st.floats(10, 500))
def test_time_reaches_the_luminosity_limit(d, b, t_ref, d_ref):
    """In time t the rms sigma_1/sqrt(t) times snr equals the flux seen through the beam, L b / 4 pi d^2."""
    model = ExposureModel(reference_time=t_ref * u.s, reference_distance=d_ref * u.Mpc)
    t = model.time_s(d, b)
    sigma1 = 1.0  # any: the limit scales out
    lum_limit = 4 * np.pi * d_ref**2 * sigma1 / np.sqrt(t_ref)  # reached on axis at d_ref in t_ref
    assert sigma1 / np.sqrt(t) == pytest.approx(lum_limit * b / (4 * np.pi * d**2), rel=1e-9)


def test_bad_values():
    with pytest.raises(PisoError):
        ExposureModel(reference_time=0 * u.s)
    with pytest.raises(PisoError):
        ExposureModel(cap=-1 * u.s)
    with pytest.raises(PisoError):
        ExposureModel.from_sensitivity(261 * u.uJy * u.s**0.5, -1 * u.erg / u.s / u.Hz)
    assert np.isinf(ExposureModel().time_s(100, 0.0))


def test_paper_luminosity():
    """4 sigma of 20 uJy at 200 Mpc: 3.83e27 erg/s/Hz (the paper's limit, recomputed in cgs)."""
    d_cm = 200 * 3.0856775814913673e24
    expect = 4 * np.pi * d_cm**2 * 4 * 20e-29
    assert PAPER_LUMINOSITY.to_value(u.erg / u.s / u.Hz) == pytest.approx(expect, rel=1e-9)


def test_vla_s_default_is_the_papers_240s():
    band = get_telescope("vla").band("S")
    assert ExposureModel.for_band(band).reference_time.to_value(u.s) == 240.0


@pytest.mark.parametrize("telescope,band", [("vla", "L"), ("meerkat", "L"), ("meerkat", "UHF"),
                                            ("atca", "16cm"), ("atca", "4cm"), ("ugmrt", "B4")])
def test_each_band_reaches_the_same_luminosity(telescope, band):
    """In its own t_ref a band's 4 sigma limit at 200 Mpc is the paper's luminosity scaled by nu^alpha."""
    b = get_telescope(telescope).band(band)
    t = ExposureModel.for_band(b, spectral_index=-0.7).reference_time
    sigma = b.rms_sqrt_time.to_value(u.uJy * u.s**0.5) / np.sqrt(t.to_value(u.s)) * 1e-29  # erg/s/cm2/Hz
    d_cm = 200 * 3.0856775814913673e24
    lum = 4 * np.pi * d_cm**2 * 4 * sigma
    nu = b.frequency.to_value(u.GHz)
    assert lum == pytest.approx(PAPER_LUMINOSITY.to_value(u.erg / u.s / u.Hz) * (nu / 3.0) ** -0.7, rel=1e-3)


@given(alpha=st.floats(-2, 2), nu=st.floats(0.1, 100))
def test_spectral_scaling(alpha, nu):
    """L(nu) / L(3 GHz) = (nu / 3)^alpha, and a flat spectrum changes nothing."""
    got = luminosity_at(nu * u.GHz, spectral_index=alpha) / PAPER_LUMINOSITY
    assert got.to_value(u.one) == pytest.approx((nu / 3) ** alpha, rel=1e-9)
    k = 300 * u.uJy * u.s**0.5
    t_flat = reference_time(k, nu * u.GHz, spectral_index=0.0).to_value(u.s)
    assert t_flat == pytest.approx(reference_time(k, 3 * u.GHz).to_value(u.s), abs=0.05)


def test_band_without_sensitivity_is_a_user_error():
    with pytest.raises(PisoError, match="--ref-time"):
        ExposureModel.for_band(get_telescope("atca").band("3mm"))
