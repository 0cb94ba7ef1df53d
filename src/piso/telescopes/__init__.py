"""Telescope profiles: site, bands, pointing limits and antenna motion.

>>> from piso.telescopes import get_telescope
>>> vla = get_telescope("vla")
>>> vla.band("S").time_to_rms("16.8 uJy").round()
<Quantity 241. s>
"""

from .profile import Band, Telescope, get_telescope, list_telescopes, read_telescope

__all__ = ["Band", "Telescope", "get_telescope", "list_telescopes", "read_telescope"]
