"""Slew model: velocity profile, cable wrap, great circles."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from piso.slew import SlewModel, axis_time, great_circle_deg
from piso.telescopes import get_telescope

FAST = settings(max_examples=60, deadline=None)


def _distance_covered(T, v, a, n=200001):
    """Integrate the fastest bang-coast-bang profile lasting ``T`` numerically.

    The profile min(a t, v, a (T - t)) accelerates at ``a``, coasts at most at
    ``v`` and stops at ``T``: the farthest any axis can go in time ``T``.
    """
    t = np.linspace(0.0, T, n)
    vel = np.minimum.reduce([a * t, np.full_like(t, v), a * (T - t)])
    return np.trapezoid(vel, t)


@pytest.mark.parametrize("v, a", [(40 / 60, 2.2), (0.5, 0.1667), (2.0, 1.0)])
@pytest.mark.parametrize("d", [0.01, 0.2, 1.0, 5.0, 120.0])
def test_trapezoid_matches_numerical_integration(d, v, a):
    T = axis_time(d, v, a)
    # the profile lasting T covers exactly d ...
    assert _distance_covered(T, v, a) == pytest.approx(d, rel=1e-6)
    # ... and any shorter one falls short, so T is the minimum time
    assert _distance_covered(0.999 * T, v, a) < d


def test_short_moves_are_acceleration_limited_atca_16_arcmin():
    """ATUG: "a 16' drive ... approximately 2.2 seconds" (800 deg/min^2)."""
    atca = SlewModel.from_telescope(get_telescope("atca"))
    d = 16 / 60
    t = axis_time(d, atca.az_rate, atca.az_accel)
    assert t == pytest.approx(2 * np.sqrt(d / atca.az_accel))
    assert t == pytest.approx(2.2, abs=0.05)  # 2.19 s, settle excluded
    # never reaches full rate: faster than rate-limited would suggest only for long moves
    assert d < atca.az_rate**2 / atca.az_accel


def test_long_moves_rate_limited_and_vla_figures():
    vla = SlewModel.from_telescope(get_telescope("vla"))
    v, a = vla.az_rate, vla.az_accel
    for d in (10.0, 60.0, 180.0):
        assert axis_time(d, v, a) == pytest.approx(d / v + v / a)
    t = [vla.slew_time(0.0, 45.0, d, 45.0)[0] for d in (10.0, 60.0, 180.0)]
    assert t == pytest.approx([21.3, 96.3, 276.3], abs=0.05)
    # 10 deg in elevation at 20 deg/min: 30 s + 0.15 s + 6 s settle
    assert vla.slew_time(0.0, 20.0, 0.0, 30.0)[0] == pytest.approx(36.15, abs=0.01)


def test_axis_time_vectorised_and_infinite_accel():
    d = np.array([0.0, 1.0, 10.0])
    assert np.allclose(axis_time(d, 1.0, np.inf), d)
    assert axis_time(d, 1.0, 1.0).shape == (3,)
    assert axis_time(0.0, 1.0, 1.0) == 0.0
    with pytest.raises(ValueError):
        axis_time(1.0, 0.0, 1.0)


@FAST
@given(
    st.floats(0, 400),
    st.floats(0, 400),
    st.floats(0.01, 5),
    st.floats(0.01, 5),
)
def test_axis_time_monotonic_subadditive_and_continuous(d1, d2, v, a):
    lo, hi = sorted((d1, d2))
    t_lo, t_hi = axis_time(lo, v, a), axis_time(hi, v, a)
    assert t_lo <= t_hi + 1e-9
    # two stops are never faster than one move
    assert axis_time(lo + hi, v, a) <= t_lo + t_hi + 1e-9
    # continuity at the triangle/trapezoid switch
    d_ramp = v * v / a
    assert axis_time(d_ramp * (1 - 1e-9), v, a) == pytest.approx(axis_time(d_ramp, v, a))


def test_zero_motion_costs_nothing_and_settle_otherwise():
    vla = SlewModel.from_telescope(get_telescope("vla"))
    assert vla.slew_time(100.0, 40.0, 100.0, 40.0)[0] == 0.0
    assert vla.slew_time(100.0, 40.0, 460.0 - 360.0, 40.0)[0] == 0.0
    assert vla.slew_time(100.0, 40.0, 100.0, 40.001)[0] > vla.settle


def test_wrap_choice_examples():
    vla = SlewModel.from_telescope(get_telescope("vla"))
    # From the far clockwise wrap, az 10 is reached at 370, not at 10.
    t, az = vla.slew_time(400.0, 30.0, 10.0, 30.0)
    assert az == 370.0 and t == pytest.approx(6 + 30 / vla.az_rate + vla.az_rate / vla.az_accel)
    # From -80 (ccw wrap), az 300 must be reached at -60.
    assert vla.slew_time(-80.0, 30.0, 300.0, 30.0)[1] == -60.0
    # From 200, az 350 is 150 deg away clockwise, not 210 ccw at -10.
    assert vla.slew_time(200.0, 30.0, 350.0, 30.0)[1] == 350.0
    with pytest.raises(ValueError):
        vla.slew_time(500.0, 30.0, 10.0, 30.0)


@pytest.mark.parametrize("name", ["vla", "meerkat", "atca", "ugmrt"])
def test_wrap_never_leaves_range(name):
    model = SlewModel.from_telescope(get_telescope(name))

    @FAST
    @given(st.floats(0, 1, allow_nan=False), st.floats(-720, 720, allow_nan=False))
    def check(frac, az_to):
        az_from = model.az_min + frac * (model.az_max - model.az_min)
        t, az = model.slew_time(az_from, 45.0, az_to, 45.0)
        assert model.az_min - 1e-9 <= az <= model.az_max + 1e-9
        assert (az - az_to) % 360.0 == pytest.approx(0.0, abs=1e-6) or (
            (az - az_to) % 360.0 == pytest.approx(360.0, abs=1e-6)
        )
        # never worse than any other legal wrap side
        for k in range(-3, 4):
            alt = az_to + 360.0 * k
            if model.az_min <= alt <= model.az_max:
                assert abs(az - az_from) <= abs(alt - az_from) + 1e-6

    check()


def test_slew_time_vectorised_and_symmetric_without_wrap_pressure():
    vla = SlewModel.from_telescope(get_telescope("vla"))
    az_from = np.array([100.0, 150.0, 200.0])
    t, az = vla.slew_time(az_from, 30.0, np.array([120.0, 250.0, 190.0]), 50.0)
    assert t.shape == az.shape == (3,)
    back, _ = vla.slew_time(az, 50.0, az_from, 30.0)
    assert np.allclose(t, back)


def test_pairwise_matrix():
    mk = SlewModel.from_telescope(get_telescope("meerkat"))
    rng = np.random.default_rng(3)
    az, el = rng.uniform(0, 360, 20), rng.uniform(20, 88, 20)
    m = mk.pairwise(az, el)
    assert m.shape == (20, 20)
    assert np.allclose(m, m.T) and np.all(np.diag(m) == 0)
    # ignoring the wrap is a lower bound on the wrapped slew
    for i in range(5):
        for j in range(5):
            wrapped, _ = mk.slew_time(mk.unwrap(0.0, az[i]), el[i], az[j], el[j])
            assert m[i, j] <= wrapped + 1e-9


def test_path_follows_wrap():
    vla = SlewModel.from_telescope(get_telescope("vla"))
    # keep turning clockwise: 0, 120, 240, 360(=0), 120 ... must stop at 445
    az = np.arange(0, 1200, 100.0) % 360
    times, unwrapped = vla.path(az, np.full(az.size, 45.0), az_start=0.0)
    assert times[0] == 0.0
    assert np.all((unwrapped >= -85) & (unwrapped <= 445))
    assert np.all(times[1:] > 0)


def test_from_telescope_units():
    tel = get_telescope("vla")
    m = tel.slew_model()
    assert m.az_rate == pytest.approx(40 / 60) and m.el_rate == pytest.approx(20 / 60)
    assert (m.az_min, m.az_max, m.settle) == (-85.0, 445.0, 6.0)


def test_great_circle():
    assert great_circle_deg(0, 0, 90, 0) == pytest.approx(90)
    assert great_circle_deg(10, 89.9, 190, 89.9) == pytest.approx(0.2)
    assert great_circle_deg(0, 0, 180, 0) == pytest.approx(180)
    tiny = great_circle_deg(0, 0, 1e-7, 0)
    assert tiny == pytest.approx(1e-7, rel=1e-6)
    out = great_circle_deg(np.zeros(3), np.zeros(3), [0, 1, 2], 0)
    assert out.shape == (3,)


@FAST
@given(*[st.floats(0, 360), st.floats(-90, 90)] * 3)
def test_great_circle_symmetric_triangle(r1, d1, r2, d2, r3, d3):
    a = great_circle_deg(r1, d1, r2, d2)
    assert a == pytest.approx(great_circle_deg(r2, d2, r1, d1), abs=1e-9)
    assert 0 <= a <= 180
    assert a <= great_circle_deg(r1, d1, r3, d3) + great_circle_deg(r3, d3, r2, d2) + 1e-9


# --- the timeline's scalar fast path (issue 12) ----------------------------------------

@FAST
@given(st.floats(-720, 720), st.floats(-90, 90), st.sampled_from(["vla", "meerkat", "atca", "ugmrt"]))
def test_scalar_move_time_is_the_array_one(d_az, d_el, name):
    """move_time_scalar gives bit for bit what the array path gives (the same IEEE operations)."""
    m = get_telescope(name).slew_model()
    ref = m.move_time(np.array([d_az, 0.0]), np.array([d_el, 0.0]))
    assert m.move_time_scalar(d_az, d_el) == ref[0]
    assert m.move_time(float(d_az), float(d_el)) == ref[0]
    assert m.move_time_scalar(0.0, 0.0) == ref[1] == 0.0
