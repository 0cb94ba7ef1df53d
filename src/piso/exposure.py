"""Integration time to reach a limiting radio luminosity (paper §2.1).

A source of spectral luminosity :math:`L` at distance :math:`d` has flux
density :math:`S = L / 4\\pi d^2`; it is detected at ``snr`` sigma when the
image noise :math:`\\sigma = \\sigma_1 / \\sqrt{t}` (radiometer equation)
times ``snr`` is :math:`S\\,b(\\theta)`, the flux seen through the primary beam
at offset :math:`\\theta`. Hence

.. math:: t(d, \\theta) = t_\\mathrm{ref}\\,(d/d_\\mathrm{ref})^4 / b(\\theta)^2,

where :math:`t_\\mathrm{ref}` reaches the limit at :math:`d_\\mathrm{ref}` on axis.
The paper uses 240 s at 200 Mpc (VLA S band, 20 µJy rms, 4 sigma).
"""

from dataclasses import dataclass

import astropy.units as u
import numpy as np

from .errors import PisoError

__all__ = ["ExposureModel"]


@dataclass(frozen=True)
class ExposureModel:
    """Time on source needed per galaxy, and the limits on a pointing's time."""

    reference_time: u.Quantity = 240 * u.s
    """Time that reaches the luminosity limit for a galaxy on axis at ``reference_distance``."""

    reference_distance: u.Quantity = 200 * u.Mpc
    """Distance at which ``reference_time`` reaches the luminosity limit."""

    cap: u.Quantity | None = None
    """Longest time for one pointing (paper §2.3); galaxies needing more are not claimed."""

    minimum: u.Quantity = 60 * u.s
    """Shortest scan worth taking (calibration and imaging overheads); a pointing
    never gets less, and galaxies reached sooner come for free."""

    def __post_init__(self):
        for name in ("reference_time", "reference_distance", "minimum"):
            value = getattr(self, name)
            if not np.isfinite(value.value) or value.value < 0 or (
                    name != "minimum" and value.value == 0):
                raise PisoError(f"exposure: {name} must be positive, got {value}")
        if self.cap is not None and not (self.cap > 0 * u.s):
            raise PisoError(f"exposure: the time cap must be positive, got {self.cap}")

    @classmethod
    def from_sensitivity(cls, rms_sqrt_time, luminosity, snr=4.0,
                         reference_distance=200 * u.Mpc, **kwargs):
        """Build the model from a telescope's sensitivity and a luminosity limit.

        Parameters
        ----------
        rms_sqrt_time : `~astropy.units.Quantity`
            Image noise times the square root of the time on source
            (e.g. ``261 uJy s(1/2)`` for the VLA at S band).
        luminosity : `~astropy.units.Quantity`
            Limiting spectral luminosity (e.g. ``3.8e27 erg / (s Hz)``).
        snr : float
            Detection threshold in units of the image noise.
        reference_distance : `~astropy.units.Quantity`
            Distance at which to express the reference time.
        """
        if snr <= 0:
            raise PisoError(f"exposure: --snr must be positive, got {snr}")
        flux = (luminosity / (4 * np.pi * reference_distance**2)).to(u.uJy)
        if not flux > 0 * u.uJy:
            raise PisoError(f"exposure: the luminosity limit must be positive, got {luminosity}")
        t_ref = ((snr * rms_sqrt_time / flux) ** 2).to(u.s)
        return cls(reference_time=t_ref, reference_distance=reference_distance, **kwargs)

    @property
    def cap_s(self):
        """Cap in seconds (infinity when there is none)."""
        return np.inf if self.cap is None else float(self.cap.to_value(u.s))

    @property
    def minimum_s(self):
        """Minimum scan in seconds."""
        return float(self.minimum.to_value(u.s))

    def on_axis_time_s(self, distance_mpc):
        """Time in seconds to reach the limit on axis, for distances in Mpc (plain numpy)."""
        t_ref = self.reference_time.to_value(u.s)
        d_ref = self.reference_distance.to_value(u.Mpc)
        return t_ref * (np.asarray(distance_mpc, dtype=float) / d_ref) ** 4

    def time_s(self, distance_mpc, response):
        """Time in seconds to reach the limit at beam power ``response`` (0 gives inf)."""
        response = np.asarray(response, dtype=float)
        with np.errstate(divide="ignore"):
            return self.on_axis_time_s(distance_mpc) / response**2

    def time(self, distance, response=1.0):
        """Units wrapper of :meth:`time_s`."""
        return self.time_s(u.Quantity(distance).to_value(u.Mpc), response) * u.s

    def limiting_luminosity(self, rms_sqrt_time, snr=4.0):
        """Spectral luminosity reached on axis at the reference distance and time."""
        rms = rms_sqrt_time / np.sqrt(self.reference_time)
        return (4 * np.pi * self.reference_distance**2 * snr * rms).to(u.erg / u.s / u.Hz)
