"""Galaxy catalogs: GLADE+ native text, or any table (ECSV, CSV, FITS, HDF5, Parquet).

>>> from piso.catalogs import read_catalog
>>> galaxies = read_catalog("GLADE+.txt")                      # doctest: +SKIP
>>> galaxies = read_catalog("mine.csv", columns="ra=RAJ2000,dec=DEJ2000,distance=Dist")  # doctest: +SKIP

Every reader returns a :class:`GalaxyCatalog` of plain numpy arrays, with
positions in degrees, distances in Mpc, stellar masses in Msun (linear).
Problems with the input raise :class:`piso.errors.PisoError` with a one-line
message naming the file and the column or row.
"""

from .glade import GLADE_PLUS_COLUMNS, read_glade_plus
from .model import M_B_SUN, M_K_SUN, GalaxyCatalog
from .synthetic import synthetic_catalog, uniform_in_area, uniform_in_volume
from .table import detect_format, luminosity_distance_mpc, parse_column_map, read_catalog

__all__ = [
    "uniform_in_area",
    "uniform_in_volume",
    "GalaxyCatalog",
    "read_catalog",
    "read_glade_plus",
    "parse_column_map",
    "luminosity_distance_mpc",
    "detect_format",
    "synthetic_catalog",
    "GLADE_PLUS_COLUMNS",
    "M_B_SUN",
    "M_K_SUN",
]
