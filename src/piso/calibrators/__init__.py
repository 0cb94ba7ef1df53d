"""Calibrators: real calibrator lists, flux-density standards, and their choice for a block."""

from .flux import pb2017_flux, standard_flux
from .readers import (
    Calibrator,
    VLABand,
    j2000_name,
    katpoint_flux,
    read_atca_list,
    read_katpoint_csv,
    read_meerkat_catalogues,
    read_sched_catalog,
    read_vla_list,
    vlbi_flux,
)
from .select import (
    DEFAULTS,
    VLA_BAND_COLUMNS,
    CalibratorSettings,
    acceptable,
    find_calibrator,
    flux_candidates,
    phase_candidates,
    resolve_settings,
)

__all__ = ["Calibrator", "VLABand", "CalibratorSettings", "DEFAULTS", "VLA_BAND_COLUMNS", "acceptable",
           "find_calibrator", "flux_candidates", "j2000_name", "katpoint_flux", "pb2017_flux",
           "phase_candidates", "read_atca_list", "read_katpoint_csv", "read_meerkat_catalogues",
           "read_sched_catalog", "read_vla_list", "resolve_settings", "standard_flux", "vlbi_flux"]
