"""Small HEALPix helpers in plain numpy (so the planning path need not import healpy).

Geometry of the RING scheme from Górski et al. (2005, ApJ 622, 759), §4: rings
``i = 1 .. 4 NSIDE - 1`` of constant z; in the polar caps ring ``i`` (or
``4 NSIDE - i``) has ``4 i`` pixels at ``phi = (j - 1/2) pi / (2 i)``, in the
equatorial belt every ring has ``4 NSIDE`` pixels at ``phi = (j - s/2) pi / (2 NSIDE)``
with ``s = (i - NSIDE + 1) mod 2``.
"""

import numpy as np

__all__ = ["disc_pixel_centres"]


def _rings(nside, i):
    """z, number of pixels, phase (in pixels) and first RING index of rings ``i``."""
    n = int(nside)
    i = np.asarray(i, np.int64)
    north, south = i < n, i > 3 * n
    ic = np.where(south, 4 * n - i, i)  # cap ring counted from its pole
    z = np.where(north | south, 1.0 - ic.astype(float) ** 2 / (3.0 * n * n), 4.0 / 3.0 - 2.0 * i / (3.0 * n))
    z = np.where(south, -z, z)
    npr = np.where(north | south, 4 * ic, 4 * n)
    shift = np.where(north | south, 0.5, 1.0 - 0.5 * ((i - n + 1) % 2))  # phi = (j0 + 1 - shift) dphi
    first = np.where(north, 2 * ic * (ic - 1),
                     np.where(south, 12 * n * n - 2 * ic * (ic + 1), 2 * n * (n - 1) + 4 * n * (i - n)))
    return z, npr, shift, first


def disc_pixel_centres(nside, ra_deg, dec_deg, radius_deg, chunk=4096):
    """The pixels whose centres lie within ``radius_deg`` of any of the points (as healpy's
    ``query_disc(..., inclusive=False)``), once each: RING indices and their centres.

    Vectorised over the points (``chunk`` at a time): every (point, ring) pair the disc
    crosses, then every pixel of that ring's bracketing phi range, tested exactly.

    Returns
    -------
    ring_index : numpy.ndarray of int64
    ra_deg, dec_deg : numpy.ndarray
        The pixel centres.
    """
    n = int(nside)
    r = np.radians(float(radius_deg))
    cos_r = np.cos(r)
    i_all = np.arange(1, 4 * n)
    neg_z_all = -_rings(n, i_all)[0]  # increasing: z falls from the north pole ring to the south
    ra_deg, dec_deg = np.atleast_1d(ra_deg).astype(float), np.atleast_1d(dec_deg).astype(float)
    out = []
    for a in range(0, ra_deg.size, chunk):
        theta = np.radians(90.0 - dec_deg[a:a + chunk])
        phi = np.radians(ra_deg[a:a + chunk] % 360.0)
        zc, sc = np.cos(theta), np.sin(theta)
        z_hi, z_lo = np.cos(np.maximum(0.0, theta - r)), np.cos(np.minimum(np.pi, theta + r))
        # rings with z_lo - 1e-12 <= z <= z_hi + 1e-12
        first_ring = np.searchsorted(neg_z_all, -(z_hi + 1e-12), side="left")
        n_rings = np.maximum(np.searchsorted(neg_z_all, -(z_lo - 1e-12), side="right") - first_ring, 0)
        p = np.repeat(np.arange(theta.size), n_rings)  # point of each (point, ring) pair
        if p.size == 0:
            continue
        i = i_all[first_ring[p] + np.arange(p.size) - np.repeat(np.cumsum(n_rings) - n_rings, n_rings)]
        z, npr, shift, first = _rings(n, i)
        zc_p, sc_p, phi_p = zc[p], sc[p], phi[p]
        st = np.sqrt(np.maximum(0.0, 1.0 - z * z))
        with np.errstate(divide="ignore", invalid="ignore"):
            x = (cos_r - z * zc_p) / (st * sc_p)
        x = np.where(st * sc_p > 0, x, np.where(z * zc_p >= cos_r, -2.0, 2.0))
        dphi = np.where(x <= -1.0, np.pi, np.arccos(np.clip(x, -1.0, 1.0)))
        lo = np.floor((phi_p - dphi) * npr / (2 * np.pi) - 1 + shift).astype(np.int64) - 1
        hi = np.ceil((phi_p + dphi) * npr / (2 * np.pi) - 1 + shift).astype(np.int64) + 1
        full = (dphi >= np.pi) | (hi - lo + 1 >= npr)
        lo = np.where(full, 0, lo)
        cnt = np.where(x > 1.0, 0, np.where(full, npr, hi - lo + 1))
        k = np.repeat(np.arange(i.size), cnt)
        j = (lo[k] + np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)) % npr[k]
        pix_phi = (j + 1 - shift[k]) * 2 * np.pi / npr[k]
        # exact test on the sphere (the bounds above are only a bracket)
        keep = z[k] * zc_p[k] + st[k] * sc_p[k] * np.cos(pix_phi - phi_p[k]) >= cos_r
        out.append(np.stack([first[k][keep] + j[keep], z[k][keep], pix_phi[keep]], axis=1))
    if not out:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    allp = np.concatenate(out)
    idx, k = np.unique(allp[:, 0].astype(np.int64), return_index=True)
    z, ph = allp[k, 1], allp[k, 2]
    return idx, np.degrees(ph) % 360.0, np.degrees(np.arcsin(np.clip(z, -1, 1)))
