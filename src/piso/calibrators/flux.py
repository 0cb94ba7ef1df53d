"""Flux-density standards: Perley & Butler (2017) and the katpoint models of the southern ones.

PB2017 (ApJS 230, 7), from the CASA ``setjy`` table ``PerleyButler2017Coeffs``
(bundled CSV export): log10(S/Jy) = sum_i a_i (log10(nu/GHz))^i. 3C48, 3C138 and
3C147 vary; their coefficients are given per epoch (1983.4-2017.0) and the flux is
interpolated linearly in time between epochs (as CASA does; held at the last epoch
after 2017.0). PKS 1934-638 and PKS 0408-65 are not in PB2017; their models come
from the MeerKAT catalogue (Reynolds 1994 and SARAO, katpoint MHz form).
"""

from __future__ import annotations

import csv
import math
from functools import lru_cache

import numpy as np

from ..errors import PisoError
from .readers import data_path, katpoint_flux

__all__ = ["pb2017_coefficients", "pb2017_flux", "standard_flux", "PB2017_ALIASES"]

#: Names of the PB2017 rows for the usual calibrator names.
PB2017_ALIASES = {"J1331+3030": "3C286", "1331+305": "3C286", "J0137+3309": "3C48", "0137+331": "3C48",
                  "J0521+1638": "3C138", "0521+166": "3C138", "J0542+4951": "3C147", "0542+498": "3C147",
                  "J1411+5212": "3C295", "J0813+4813": "3C196"}


@lru_cache(maxsize=None)
def pb2017_coefficients(path=None):
    """``{source: [(epoch, coeffs tuple, fmin_ghz, fmax_ghz), ...]}`` sorted by epoch."""
    path = data_path("PerleyButler2017Coeffs.csv") if path is None else path
    out = {}
    with open(path, newline="") as fh:
        rows = csv.DictReader(line for line in fh if not line.startswith("#"))
        for r in rows:
            n = int(r["n_coeffs"])
            coeffs = tuple(float(r[f"a{i}"]) for i in range(n))
            out.setdefault(r["source"].upper(), []).append(
                (float(r["epoch"]), coeffs, float(r["valid_fmin_ghz"]), float(r["valid_fmax_ghz"])))
    return {k: sorted(v) for k, v in out.items()}


def _eval(coeffs, freq_ghz):
    x = math.log10(freq_ghz)
    return sum(a * x**i for i, a in enumerate(coeffs))


def pb2017_flux(source, freq_ghz, epoch=None):
    """PB2017 flux density (Jy) of ``source`` (3C286, J1331+3030, ...) at ``freq_ghz``.

    ``epoch`` (decimal year) matters for 3C48, 3C138 and 3C147; default the last (2017.0).
    NaN outside the model's valid range.
    """
    key = PB2017_ALIASES.get(str(source).upper(), str(source).upper().replace(" ", ""))
    table = pb2017_coefficients()
    if key not in table:
        raise PisoError(f"{source!r} is not a Perley-Butler 2017 source ({', '.join(sorted(table))})")
    rows = table[key]
    fmin, fmax = rows[-1][2], rows[-1][3]
    if not fmin <= freq_ghz <= fmax:
        return float("nan")
    epochs = np.array([r[0] for r in rows])
    logs = np.array([_eval(r[1], freq_ghz) for r in rows])
    e = epochs[-1] if epoch is None else float(epoch)
    return float(10 ** np.interp(e, epochs, logs))


def standard_flux(cal, freq_ghz, epoch=None):
    """Model flux density (Jy) of a flux calibrator record: PB2017 if it is a PB2017
    source, else its katpoint model; NaN if neither."""
    for name in cal.names():
        key = PB2017_ALIASES.get(str(name).upper(), str(name).upper())
        if key in pb2017_coefficients():
            return pb2017_flux(key, freq_ghz, epoch)
    if cal.flux_model:
        return katpoint_flux(cal.flux_model, freq_ghz * 1000.0)
    return float("nan")
