"""The paper's BNS population as a LIGO-LW ``sim_inspiral`` table (Rana & Mooley 2019 §4).

1.4 + 1.4 Msun, non-spinning, isotropic in position and orientation, uniform in
*Euclidean* volume (p(d) ~ d^2) out to ``max_distance`` (225 Mpc), merger times
spread over a year. ``bayestar-inject`` samples uniform in comoving volume with
redshifted masses, which is not the paper's population, hence this writer.

Optionally the sources are put in catalog galaxies drawn by weight
(:func:`write_population` with ``hosts=``), so that a real catalog can score
"host found" by galaxy id.
"""

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["Population", "draw_population", "read_injections", "write_population"]

GPS_START = 1_000_000_000.0
YEAR_S = 365.25 * 86400.0


@dataclass
class Population:
    """Parameters of the simulated binaries (the paper's defaults)."""

    n: int = 2000
    max_distance_mpc: float = 225.0
    min_distance_mpc: float = 0.0
    mass1: float = 1.4
    mass2: float = 1.4
    waveform: str = "TaylorF2threePointFivePN"
    f_low: float = 25.0
    seed: int = 1


def draw_population(pop: Population, hosts=None, host_weight="mass"):
    """Columns of the population (dict of arrays, angles in radians, distance in Mpc).

    With ``hosts`` (a :class:`~piso.catalogs.GalaxyCatalog`) the positions and
    distances are those of galaxies within the distance range drawn with
    probability proportional to ``host_weight``; column ``host_id`` names them.
    """
    rng = np.random.default_rng(pop.seed)
    n = int(pop.n)
    cols = {}
    if hosts is None:
        lo3, hi3 = pop.min_distance_mpc**3, pop.max_distance_mpc**3
        cols["distance"] = np.cbrt(lo3 + rng.uniform(0, 1, n) * (hi3 - lo3))
        cols["longitude"] = rng.uniform(0, 2 * np.pi, n)
        cols["latitude"] = np.arcsin(rng.uniform(-1, 1, n))
    else:
        from ..weighting import galaxy_weights

        w = galaxy_weights(hosts, host_weight, "median")
        d = hosts.distance_mpc
        ok = np.isfinite(w) & (w > 0) & (d >= pop.min_distance_mpc) & (d <= pop.max_distance_mpc)
        if not ok.any():
            raise ValueError("no host galaxy with a weight within the distance range")
        idx = np.flatnonzero(ok)
        pick = rng.choice(idx, n, p=w[idx] / w[idx].sum())
        cols["distance"] = d[pick]
        cols["longitude"] = np.deg2rad(hosts.ra_deg[pick])
        cols["latitude"] = np.deg2rad(hosts.dec_deg[pick])
        cols["host_id"] = hosts.id[pick]
    cols["inclination"] = np.arccos(rng.uniform(-1, 1, n))
    cols["polarization"] = rng.uniform(0, 2 * np.pi, n)
    cols["coa_phase"] = rng.uniform(-np.pi, np.pi, n)
    cols["time_geocent"] = GPS_START + rng.uniform(0, YEAR_S, n)
    return cols


def write_population(path, pop: Population, hosts=None, host_weight="mass"):
    """Write the population to a (gzipped if ``.gz``) LIGO-LW XML file; returns the columns."""
    import lal
    from igwn_ligolw import ligolw, lsctables
    from igwn_ligolw import utils as ligolw_utils

    cols = draw_population(pop, hosts=hosts, host_weight=host_weight)
    xmldoc = ligolw.Document()
    root = xmldoc.appendChild(ligolw.LIGO_LW())
    params = {k: v for k, v in asdict(pop).items()}
    process = xmldoc.register_process("piso-simulate", params)
    sims = root.appendChild(lsctables.SimInspiralTable.new())
    m1, m2 = pop.mass1, pop.mass2
    mtot = m1 + m2
    eta = m1 * m2 / mtot**2
    for i in range(int(pop.n)):
        row = dict.fromkeys(sims.validcolumns, None)
        row.update(
            process_id=process.process_id, simulation_id=sims.get_next_id(),
            waveform=pop.waveform, f_lower=pop.f_low, mass1=m1, mass2=m2,
            mchirp=mtot * eta**0.6, eta=eta,
            spin1x=0.0, spin1y=0.0, spin1z=0.0, spin2x=0.0, spin2y=0.0, spin2z=0.0,
            distance=float(cols["distance"][i]), longitude=float(cols["longitude"][i]),
            latitude=float(cols["latitude"][i]), inclination=float(cols["inclination"][i]),
            polarization=float(cols["polarization"][i]), coa_phase=float(cols["coa_phase"][i]),
        )
        t = lal.LIGOTimeGPS(float(cols["time_geocent"][i]))
        row["geocent_end_time"], row["geocent_end_time_ns"] = t.gpsSeconds, t.gpsNanoSeconds
        sims.appendRow(**row)
    process.set_end_time_now()
    ligolw_utils.write_filename(xmldoc, str(path), compress="gz" if str(path).endswith(".gz") else False)
    return cols


def read_injections(path):
    """Found injections and their coincs from a ``bayestar-realize-coincs`` output file.

    Returns a dict of arrays: ``coinc_event_id``, ``simulation_id``, ``ra_deg``,
    ``dec_deg``, ``distance_mpc``, ``inclination_rad``, ``snr`` (network).
    """
    from igwn_ligolw import lsctables
    from igwn_ligolw import utils as ligolw_utils

    class Handler(lsctables.ligolw.LIGOLWContentHandler):
        pass

    doc = ligolw_utils.load_filename(str(path), contenthandler=Handler)
    sims = lsctables.SimInspiralTable.get_table(doc)
    coincs = lsctables.CoincTable.get_table(doc)
    cmap = lsctables.CoincMapTable.get_table(doc)
    cinsp = lsctables.CoincInspiralTable.get_table(doc)
    snr = {int(r.coinc_event_id): float(r.snr) for r in cinsp}
    by_sim_coinc = {}
    for r in cmap:
        by_sim_coinc.setdefault(int(r.coinc_event_id), {})[r.table_name] = int(r.event_id)
    sim_by_id = {int(s.simulation_id): s for s in sims}
    out = {k: [] for k in ("coinc_event_id", "simulation_id", "ra_deg", "dec_deg", "distance_mpc",
                           "inclination_rad", "snr")}
    detection = set(snr)
    for c in coincs:
        m = by_sim_coinc.get(int(c.coinc_event_id), {})
        if "sim_inspiral" in m and "coinc_event" in m and m["coinc_event"] in detection:
            s = sim_by_id[m["sim_inspiral"]]
            cid = m["coinc_event"]
            out["coinc_event_id"].append(cid)
            out["simulation_id"].append(int(s.simulation_id))
            out["ra_deg"].append(np.rad2deg(s.longitude) % 360)
            out["dec_deg"].append(np.rad2deg(s.latitude))
            out["distance_mpc"].append(float(s.distance))
            out["inclination_rad"].append(float(s.inclination))
            out["snr"].append(snr[cid])
    order = np.argsort(out["coinc_event_id"])
    return {k: np.asarray(v)[order] for k, v in out.items()}
