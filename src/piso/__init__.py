"""piso: Pointing, Integration-time and Slew Optimisation (Rana & Mooley 2019).

The package follows the paper's flowchart:

1. :mod:`piso.localization` -- read the 3D GW localization (HEALPix, flat or multi-order).
2. :mod:`piso.catalogs`     -- read a galaxy catalog (GLADE+ native or any table).
3. :mod:`piso.weighting`    -- galaxy-weighted probability: dP/dV at each galaxy x weight.
4. :mod:`piso.beams`        -- the telescope's tapered primary beam, cut at a power point.
5. :mod:`piso.exposure`     -- integration time to reach a limiting luminosity, T ~ (d^2/b)^2.
6. :mod:`piso.placement`    -- candidate beams shifted to maximise probability against time.
7. :mod:`piso.planner`      -- greedy selection of beams (PISO) and the galaxy-ranked baseline.
"""

from ._config import configure_offline_lazily

configure_offline_lazily()

__version__ = "0.1.0"
