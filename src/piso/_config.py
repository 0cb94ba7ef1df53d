"""Process-wide settings that keep piso offline."""


def configure_offline():
    """Stop astropy from downloading anything at run time.

    IERS-A tables are not fetched (the bundled IERS-B/``astropy-iers-data``
    tables are used, with a warning-free fallback for dates past their end).
    """
    from astropy.utils import iers

    iers.conf.auto_download = False
    iers.conf.auto_max_age = None
    iers.conf.iers_degraded_accuracy = "warn"
