"""Synthetic files in the exact GLADE+ text format, for tests and benchmarks.

40 single-space-separated columns, no header, ``null`` for missing values, with
the fractions of ``null`` per column of the first 101 lines of the real
``GLADE+.txt`` (2MASS, WISE, HyperLEDA groups missing together), a few per cent
quasars, positions uniform on the sky and distances with p(d) ~ d^2. Written
streaming, so any size fits in memory.
"""

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

__all__ = ["write_synthetic_glade_plus"]

_C_KM_S = 299792.458
_H0 = 67.7  # km/s/Mpc, for z ~ H0 d / c


def _text(values, missing=None):
    """A column as GLADE+ text: numbers in shortest form, ``null`` where ``missing``."""
    array = pa.array(values)
    if missing is not None:
        array = pc.if_else(pa.array(missing), pa.scalar(None, array.type), array)
    return pc.cast(array, pa.string()).fill_null("null")


def _block(rng, first_id, n, *, quasar_fraction, max_distance_mpc, null_distance_fraction):
    u = lambda: rng.uniform(size=n)
    ids = np.arange(first_id, first_id + n)
    quasar = u() < quasar_fraction
    ra = np.round(rng.uniform(0, 360, n), 6)
    dec = np.round(np.rad2deg(np.arcsin(rng.uniform(-1, 1, n))), 6)
    distance = np.round(max_distance_mpc * np.cbrt(u()), 6)  # p(d) ~ d^2
    no_distance = u() < null_distance_fraction
    z_cmb = np.round(distance * _H0 / _C_KM_S, 7)
    z_helio = np.round(z_cmb + rng.normal(0, 1e-3, n), 7)
    with np.errstate(divide="ignore"):
        modulus = 5 * np.log10(distance) + 25
    mag_b = np.round(rng.normal(-19.5, 1.2, n) + modulus, 3)
    no_2mass, no_wise, no_leda = u() < 0.29, u() < 0.18, u() < 0.55
    no_mass = no_wise | (u() < 0.85)
    mag_k = np.round(mag_b - rng.normal(3.5, 0.4, n), 3)
    mag_w1 = np.round(mag_k + rng.normal(0.3, 0.1, n), 3)
    mass = np.round(10 ** rng.normal(0.0, 0.5, n), 3)  # 1e10 Msun
    name = np.char.add("N", ids.astype(str))
    ra_h = np.char.zfill((ra / 15 * 1e6).astype(np.int64).astype(str), 8)
    dec_s = np.char.zfill((np.abs(dec) * 1e5).astype(np.int64).astype(str), 7)
    sign = np.where(dec < 0, "-", "+")
    two_mass = np.char.add(np.char.add(ra_h, sign), dec_s)
    wise = np.char.add("J", two_mass)
    quasar_name = np.char.add("Q", two_mass)
    small = lambda scale: np.round(np.abs(rng.normal(0, scale, n)) + scale / 10, 6)
    flag = lambda p: (u() < p).astype(np.int8)
    dist_flag = np.where(no_distance, 0, np.where(u() < 0.8, 1, 3)).astype(np.int8)
    columns = [
        _text(ids),
        _text(rng.integers(1, 6_000_000, n), no_leda),
        _text(name, no_leda),
        _text(name, no_leda | (u() < 0.02)),
        _text(two_mass, no_2mass),
        _text(wise, no_wise),
        _text(quasar_name, ~quasar),
        pa.array(np.where(quasar, "Q", "G")),
        _text(ra),
        _text(dec),
        _text(mag_b),
        _text(small(0.1), u() < 0.45),
        _text(flag(0.55)),
        _text(np.round(mag_b - modulus, 4), no_distance | (u() < 0.01)),
        _text(np.round(mag_k + 0.9, 3), no_2mass),
        _text(small(0.02), no_2mass),
        _text(np.round(mag_k + 0.2, 3), no_2mass),
        _text(small(0.02), no_2mass),
        _text(mag_k, no_2mass),
        _text(small(0.02), no_2mass),
        _text(mag_w1, no_wise),
        _text(small(0.05), no_wise | (u() < 0.97)),
        _text(np.round(mag_w1 - 0.1, 3), no_wise | (u() < 0.04)),
        _text(small(0.1), no_wise | (u() < 0.97)),
        _text(flag(0.03)),
        _text(np.round(mag_b + 0.3, 3), u() < 0.45),
        _text(small(0.1), u() < 0.43),
        _text(z_helio, no_distance),
        _text(z_cmb, no_distance),
        _text(flag(0.98)),
        _text(small(5e-4), u() < 0.02),
        _text(small(1e-4), no_distance),
        _text(distance, no_distance),
        _text(np.round(distance * 0.15, 6), no_distance | (u() < 0.02)),
        _text(dist_flag),
        _text(mass, no_mass),
        _text(np.round(mass * 0.3, 3), no_mass),
        _text(flag(0.5), no_wise | (u() < 0.1)),
        _text(np.round(np.log10(mass) + 3.6, 2), no_mass),
        _text(np.full(n, 0.8), no_mass),
    ]
    return pa.table(columns, names=[f"f{i}" for i in range(len(columns))])


def write_synthetic_glade_plus(path, n_rows, *, seed=0, block_rows=200_000, quasar_fraction=0.03,
                               max_distance_mpc=1000.0, null_distance_fraction=0.01):
    """Write ``n_rows`` random GLADE+ lines to ``path`` (streaming, ``block_rows`` at a time).

    Parameters
    ----------
    path : path-like
        Output text file.
    n_rows : int
        Lines to write (galaxies and quasars).
    seed : int
        Random seed (the same seed gives the same file).
    block_rows : int
        Lines generated at a time.
    quasar_fraction : float
        Fraction of rows with object type ``Q``.
    max_distance_mpc : float
        Largest d_L; p(d) ~ d^2 below it.
    null_distance_fraction : float
        Fraction of rows with ``null`` d_L (and redshifts), dist flag 0.

    Returns
    -------
    path
    """
    rng = np.random.default_rng(seed)
    options = pacsv.WriteOptions(include_header=False, delimiter=" ", quoting_style="none")
    with open(path, "wb") as f:
        for first in range(0, int(n_rows), block_rows):
            n = min(block_rows, int(n_rows) - first)
            table = _block(rng, first + 1, n, quasar_fraction=quasar_fraction,
                           max_distance_mpc=max_distance_mpc, null_distance_fraction=null_distance_fraction)
            pacsv.write_csv(table, f, write_options=options)
    return path
