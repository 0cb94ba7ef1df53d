"""Reproducing Rana & Mooley (2019) §4-§6: simulate, plan every event, tabulate and plot.

* :mod:`piso.study.population` -- the paper's BNS population (sim_inspiral writer)
* :mod:`piso.study.simulate` -- BAYESTAR via ligo.skymap's tools, resumable, on Dask
* :mod:`piso.study.catalogs` -- the synthetic complete catalog (n_gal,50) and the hosts
* :mod:`piso.study.campaign` -- PISO and galaxy-ranked for every event, on Dask, resumable
* :mod:`piso.study.incompleteness` -- §6: half the galaxies for scheduling, all for scoring
* :mod:`piso.study.tables`, :mod:`piso.study.figures` -- Table 2 and Figs. 3, 4, 6, 7 analogs
"""

from .campaign import CampaignSettings, find_events, gather, run_campaign, run_event
from .catalogs import CatalogSpec, event_catalog, n_gal_50, parse_catalog_spec
from .population import Population, draw_population, read_injections, write_population
from .simulate import SimulationSettings, prepare_simulation, simulate

__all__ = [
           "CampaignSettings",
           "CatalogSpec",
           "Population",
           "SimulationSettings",
           "draw_population",
           "event_catalog",
           "find_events",
           "gather",
           "n_gal_50",
           "parse_catalog_spec",
           "prepare_simulation",
           "read_injections",
           "run_campaign",
           "run_event",
           "simulate",
           "write_population",
]
