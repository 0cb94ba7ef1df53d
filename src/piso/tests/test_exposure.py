"""The integration-time model against the radiometer equation."""

import astropy.units as u
import numpy as np
import pytest
from hypothesis import given, strategies as st

from piso.errors import PisoError
from piso.exposure import ExposureModel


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
