"""Visibility against astropy AltAz and astroplan, and the FACTS [C] figures."""

import socket
import warnings

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import AltAz, SkyCoord, get_sun
from astropy.time import Time

from piso.errors import PisoError
from piso.telescopes import get_telescope
from piso.visibility import (
    SIDEREAL_DAY,
    altaz,
    fraction_up,
    next_time_up,
    observable_mask,
    observable_window,
    rise_set,
)

START = Time("2026-12-14T00:00:00")
RNG = np.random.default_rng(42)
RA = RNG.uniform(0, 360, 60)
DEC = np.degrees(np.arcsin(RNG.uniform(-1, 1, 60)))


@pytest.fixture(autouse=True)
def no_network(monkeypatch):
    """Nothing here may reach the network (IERS, leap seconds, ephemerides)."""

    def refuse(*args, **kwargs):
        raise OSError("network access attempted")

    monkeypatch.setattr(socket.socket, "connect", refuse)


@pytest.mark.parametrize("name", ["vla", "meerkat", "atca", "ugmrt"])
@pytest.mark.parametrize("when", ["2026-03-01T05:00", "2027-10-20T21:00"])
def test_altaz_matches_astropy(name, when):
    tel = get_telescope(name)
    times = Time(when) + np.linspace(0, 1, 13) * u.day
    az, el = altaz(tel, RA, DEC, times)
    assert az.shape == el.shape == (RA.size, times.size)
    ref = SkyCoord(RA[:, None] * u.deg, DEC[:, None] * u.deg).transform_to(
        AltAz(obstime=times[None, :], location=tel.location)
    )
    d_el = np.abs(el - ref.alt.deg) * 3600
    d_az = np.abs((az - ref.az.deg + 180) % 360 - 180) * np.cos(np.radians(el)) * 3600
    assert d_el.max() < 60  # the 1' requirement; measured < 1"
    assert d_el.max() < 2 and d_az.max() < 2


def test_altaz_broadcasting_and_scalar():
    az, el = altaz("vla", 10.0, 20.0, START)
    assert np.ndim(az) == 0 and np.ndim(el) == 0
    az, el = altaz("vla", RA[:5], DEC[:5], START)
    assert el.shape == (5,)
    assert np.all((az >= 0) & (az < 360))


def test_altaz_past_iers_table_is_quiet_and_close():
    """Past the bundled IERS-A predictions astropy holds the last values."""
    t = Time("2028-06-01T00:00") + np.linspace(0, 1, 5) * u.day
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        az, el = altaz("vla", RA[:10], DEC[:10], t)
    assert np.all(np.isfinite(el))


def test_rise_set_matches_astroplan():
    astroplan = pytest.importorskip("astroplan")
    tel = get_telescope("vla")
    ra = np.array([10.0, 100.0, 200.0, 300.0, 45.0])
    dec = np.array([-40.0, -30.0, 0.0, 30.0, 60.0])
    vis = rise_set(tel, ra, dec, START)
    obs = astroplan.Observer(location=tel.location)
    targets = SkyCoord(ra * u.deg, dec * u.deg)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rise = obs.target_rise_time(START, targets, which="next", horizon=8 * u.deg)
        set_ = obs.target_set_time(START, targets, which="next", horizon=8 * u.deg)
    assert np.abs((vis.rise - rise).to_value(u.s)).max() < 60  # measured < 5 s
    assert np.abs((vis.set - set_).to_value(u.s)).max() < 60


@pytest.mark.parametrize("name", ["vla", "meerkat"])
def test_rise_set_matches_fine_grid(name):
    tel = get_telescope(name)
    h = tel.elevation_limit.to_value(u.deg)
    vis = rise_set(tel, RA, DEC, START)
    grid = START + np.arange(0, 1441) * u.min
    _, el = altaz(tel, RA, DEC, grid)
    up = el >= h
    assert np.array_equal(up[:, 0], vis.up_at_start)
    assert np.array_equal(up.all(axis=1), vis.always_up)
    assert np.array_equal(~up.any(axis=1), vis.never_up)
    for i in np.flatnonzero(~vis.always_up & ~vis.never_up):
        rises = np.flatnonzero(~up[i, :-1] & up[i, 1:])
        sets = np.flatnonzero(up[i, :-1] & ~up[i, 1:])
        t_rise = (vis.rise[i] - START).to_value(u.min)
        t_set = (vis.set[i] - START).to_value(u.min)
        assert rises[0] <= t_rise <= rises[0] + 1
        assert sets[0] <= t_set <= sets[0] + 1
        # Elevation is at the horizon at the analytic times.
        _, e = altaz(tel, RA[i], DEC[i], Time([vis.rise[i], vis.set[i]]))
        assert np.allclose(e, h, atol=0.01)


def test_circumpolar_and_never_up_at_vla():
    vis = rise_set("vla", [30.0, 30.0], [80.0, -60.0], START)
    assert vis.always_up.tolist() == [True, False]
    assert vis.never_up.tolist() == [False, True]
    assert vis.rise.mask.all() and vis.set.mask.all()
    assert vis.time_up[0].to_value(u.s) == pytest.approx(SIDEREAL_DAY)
    assert vis.time_up[1] == 0 * u.h


@pytest.mark.parametrize(
    "name, dec, hours",
    [("vla", -40, 5.1), ("vla", -30, 7.2), ("ugmrt", -40, 6.1)],  # FACTS [C]
)
def test_time_up_matches_facts(name, dec, hours):
    vis = rise_set(name, 0.0, dec, START)
    assert vis.time_up.to_value(u.h) == pytest.approx(hours, abs=0.06)  # a few minutes
    # and the set - rise interval says the same
    w = observable_window(name, 0.0, dec, vis.rise + 1 * u.s, sun_avoidance=0)
    assert w.duration.to_value(u.h) == pytest.approx(vis.time_up.to_value(u.h), abs=1e-3)


def test_transit_and_max_elevation():
    vis = rise_set("vla", 123.0, 20.0, START)
    lat = get_telescope("vla").location.lat.deg
    assert vis.max_elevation.to_value(u.deg) == pytest.approx(90 - abs(lat - 20), abs=0.5)
    _, e = altaz("vla", 123.0, 20.0, vis.transit + [-60, 0, 60] * u.s)
    assert e[1] >= e[0] and e[1] >= e[2]
    assert 0 <= (vis.transit - START).to_value(u.s) < SIDEREAL_DAY


def test_observable_window_reasons():
    # Sun on 2026-12-14 is near RA 262, Dec -23.
    ra = [262.4, 30.0, 30.0, 30.0, 150.0]
    dec = [-23.2, -45.0, -60.0, 80.0, 10.0]
    w = observable_window("vla", ra, dec, START)
    assert w.reason.tolist() == [
        "sun too close",
        "below declination limit",
        "below declination limit",
        "",
        "",
    ]
    assert w.observable.tolist() == [False, False, False, True, True]
    assert w.start.mask.tolist() == [True, True, True, False, False]
    assert w.sun_separation[0] < 2 * u.deg
    # circumpolar: the whole session
    assert w.duration[3].to_value(u.h) == pytest.approx(24)
    assert w.duration[0] == 0 * u.h
    # MeerKAT's practical northern limit (+33) comes before the geometric one
    w2 = observable_window("meerkat", [0.0, 0.0], [40.0, 60.0], START)
    assert w2.reason.tolist() == ["above declination limit", "above declination limit"]
    # inside the declination limits but never above a 60 deg horizon
    w3 = observable_window("vla", [0.0, 0.0], [-35.0, 34.0], START, horizon=60 * u.deg)
    assert w3.reason.tolist() == ["never rises above elevation limit", ""]


def test_observable_window_up_at_start_and_end_clip():
    tel = get_telescope("vla")
    vis = rise_set(tel, RA, DEC, START)
    end = START + 6 * u.h
    w = observable_window(tel, RA, DEC, START, end=end, sun_avoidance=0)
    for i in np.flatnonzero(w.observable):
        assert START <= w.start[i] < w.end[i] <= end
        if vis.up_at_start[i]:
            assert w.start[i] == START
    not_yet = ~vis.up_at_start & ~vis.never_up & (vis.rise > end)
    inside = (DEC >= -40)
    assert set(w.reason[not_yet & inside]) <= {"does not rise before end"}
    with pytest.raises(PisoError):
        observable_window(tel, 0, 0, START, end=START - 1 * u.h)


def _region():
    rng = np.random.default_rng(7)
    ra = rng.normal(150, 6, 3000) % 360
    dec = rng.normal(-10, 6, 3000)
    return ra, dec, rng.uniform(0, 1, ra.size)


def test_next_time_up_exact_against_fraction():
    ra, dec, p = _region()
    t = next_time_up("vla", ra, dec, p, START)
    assert START <= t < START + 1 * u.day
    assert fraction_up("vla", ra, dec, p, t + 0.5 * u.s) >= 0.5
    assert fraction_up("vla", ra, dec, p, t - 0.5 * u.s) < 0.5
    # and a 2-min grid finds the same crossing
    grid = START + np.arange(0, 720) * 2 * u.min
    f = fraction_up("vla", ra, dec, p, grid)
    first = grid[np.argmax(f >= 0.5)]
    assert 0 <= (first - t).to_value(u.s) <= 120


def test_next_time_up_when_already_up_and_never():
    ra, dec, p = _region()
    t = next_time_up("vla", ra, dec, p, START)
    assert next_time_up("vla", ra, dec, p, t + 60 * u.s) == t + 60 * u.s
    with pytest.raises(PisoError, match="never rises"):
        next_time_up("vla", [0.0, 10.0], [-70.0, -75.0], [0.5, 0.5], START)


def test_next_time_up_partial_region_warns():
    # 30% of the probability is below the VLA declination limit
    ra = np.array([100.0, 101.0, 100.0])
    dec = np.array([10.0, 11.0, -60.0])
    p = np.array([0.35, 0.35, 0.3])
    with pytest.warns(UserWarning, match="at most 0.7"):
        t = next_time_up("vla", ra, dec, p, START, min_fraction=0.9)
    assert fraction_up("vla", ra, dec, p, t + 1 * u.s) == pytest.approx(0.7)


@pytest.mark.parametrize("when", ["2026-12-15T10:00:00", "2027-06-01T03:00:00"])
@pytest.mark.parametrize("name", ["vla", "meerkat"])
def test_observable_mask_matches_observable_window(name, when):
    """The vectorised mask (one Sun per hour) gives the windows of observable_window (Sun per target)."""
    tel = get_telescope(name)
    rng = np.random.default_rng(len(name) * 1000 + int(when[5:7]))
    ra, dec = rng.uniform(0, 360, 3000), np.rad2deg(np.arcsin(rng.uniform(-1, 1, 3000)))
    start = Time(when)
    sun = get_sun(start + 3 * u.h)  # put targets near the Sun-avoidance edge too
    ra[:500] = sun.ra.deg + rng.uniform(-1, 1, 500) * (tel.sun_avoidance.to_value(u.deg) + 2)
    dec[:500] = np.clip(sun.dec.deg + rng.uniform(-3, 3, 500), -89, 89)
    for hours, min_s in ((7.5, 60.0), (2.0, 1800.0)):
        end = start + hours * u.h
        win = observable_window(tel, ra, dec, start, end)
        expected = win.observable & (win.duration.to_value(u.s) >= min_s)
        mask = observable_mask(tel, ra, dec, start, end, min_duration=min_s * u.s)
        # only targets within a second of a limit may differ
        differ = np.flatnonzero(mask != expected)
        near_sun = np.abs(win.sun_separation.to_value(u.deg) - tel.sun_avoidance.to_value(u.deg)) < 1e-3
        near_len = np.abs(win.duration.to_value(u.s) - min_s) < 1.0
        assert np.all(near_sun[differ] | near_len[differ]), differ
        assert expected.sum() > 100 and (~expected).sum() > 100
    assert observable_mask("vla", [10.0], [-60.0], start, start + 1 * u.h).tolist() == [False]
