"""Integration time to reach a limiting radio luminosity (paper §2.1).

A source of spectral luminosity :math:`L` at distance :math:`d` has flux
density :math:`S = L / 4\\pi d^2`; it is detected at ``snr`` sigma when the
image noise :math:`\\sigma = \\sigma_1 / \\sqrt{t}` (radiometer equation)
times ``snr`` is :math:`S\\,b(\\theta)`, the flux seen through the primary beam
at offset :math:`\\theta`. Hence

.. math:: t(d, \\theta) = t_\\mathrm{ref}\\,(d/d_\\mathrm{ref})^4 / b(\\theta)^2,

where :math:`t_\\mathrm{ref}` reaches the limit at :math:`d_\\mathrm{ref}` on axis.
The paper uses 240 s at 200 Mpc (VLA S band, 20 µJy rms, 4 sigma).

One physical limit for every telescope: the default limit is the paper's luminosity,
:data:`PAPER_LUMINOSITY` (4 x 20 µJy at 200 Mpc, 3.83e27 erg/s/Hz at 3 GHz), scaled to the
observing frequency with an afterglow spectrum :math:`L_\\nu \\propto \\nu^\\alpha`
(:data:`DEFAULT_SPECTRAL_INDEX`, optically thin synchrotron) and turned into a reference time
with the band's own sensitivity, :math:`t_\\mathrm{ref} = (\\mathrm{snr}\\,\\sigma_1 / S_\\nu)^2`
(:func:`reference_time`).
"""

from dataclasses import dataclass

import astropy.units as u
import numpy as np

from .errors import PisoError

__all__ = ["ExposureModel", "PAPER_LUMINOSITY", "PAPER_FREQUENCY", "DEFAULT_SPECTRAL_INDEX",
           "luminosity_at", "reference_time"]

PAPER_RMS = 20 * u.uJy
"""The paper's rms in :data:`PAPER_TIME` on the VLA at S band (Rana & Mooley 2019, §5)."""
PAPER_TIME = 240 * u.s
"""The paper's time per galaxy at :data:`PAPER_DISTANCE`."""
PAPER_SNR = 4.0
"""The paper's detection threshold (sigma)."""
PAPER_DISTANCE = 200 * u.Mpc
"""The paper's reference distance."""
PAPER_FREQUENCY = 3 * u.GHz
"""Frequency at which the paper's limit is set (VLA S band centre)."""
PAPER_LUMINOSITY = (4 * np.pi * PAPER_DISTANCE**2 * PAPER_SNR * PAPER_RMS).to(u.erg / u.s / u.Hz)
"""The paper's limiting spectral luminosity at 3 GHz: 4 sigma of 20 µJy at 200 Mpc, 3.83e27 erg/s/Hz."""
DEFAULT_SPECTRAL_INDEX = -0.7
"""Afterglow spectral index alpha (S ∝ nu^alpha): optically thin synchrotron, p ≈ 2.4."""


def luminosity_at(frequency, luminosity=PAPER_LUMINOSITY, spectral_index=DEFAULT_SPECTRAL_INDEX,
                  luminosity_frequency=PAPER_FREQUENCY):
    """The limiting spectral luminosity ``luminosity`` (set at ``luminosity_frequency``) at ``frequency``.

    Parameters
    ----------
    frequency, luminosity_frequency : `~astropy.units.Quantity`
        Observing frequency, and the frequency at which ``luminosity`` is given.
    luminosity : `~astropy.units.Quantity`
        Spectral luminosity (erg/s/Hz).
    spectral_index : float
        alpha of L_nu ∝ nu^alpha.
    """
    if not np.isfinite(spectral_index):
        raise PisoError(f"--spectral-index must be finite, got {spectral_index}")
    ratio = (u.Quantity(frequency) / u.Quantity(luminosity_frequency)).to_value(u.one)
    if not ratio > 0:
        raise PisoError(f"exposure: frequencies must be positive, got {frequency} and {luminosity_frequency}")
    return (u.Quantity(luminosity) * ratio**spectral_index).to(u.erg / u.s / u.Hz)


def reference_time(rms_sqrt_time, frequency, luminosity=PAPER_LUMINOSITY, snr=PAPER_SNR,
                   spectral_index=DEFAULT_SPECTRAL_INDEX, reference_distance=PAPER_DISTANCE,
                   luminosity_frequency=PAPER_FREQUENCY):
    """Time on axis that reaches ``luminosity`` (scaled to ``frequency``) at ``reference_distance``.

    t_ref = (snr sigma_1 / S)^2 with S = L(nu) / 4 pi d^2 and sigma_1 = ``rms_sqrt_time`` (radiometer
    equation, sigma = sigma_1 / sqrt(t)). Rounded to 0.1 s (so the paper's VLA S-band setup gives
    240.0 s, not 240.0000001 s).

    Returns
    -------
    `~astropy.units.Quantity`
        Seconds.
    """
    if snr <= 0:
        raise PisoError(f"exposure: --snr must be positive, got {snr}")
    lum = luminosity_at(frequency, luminosity, spectral_index, luminosity_frequency)
    flux = (lum / (4 * np.pi * u.Quantity(reference_distance) ** 2)).to(u.uJy)
    if not flux > 0 * u.uJy:
        raise PisoError(f"exposure: the luminosity limit must be positive, got {luminosity}")
    t = ((snr * u.Quantity(rms_sqrt_time) / flux) ** 2).to_value(u.s)
    return round(t, 1) * u.s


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

    @classmethod
    def for_band(cls, band, luminosity=PAPER_LUMINOSITY, snr=PAPER_SNR, spectral_index=DEFAULT_SPECTRAL_INDEX,
                 reference_distance=PAPER_DISTANCE, frequency=None, **kwargs):
        """The model of a telescope band (:class:`piso.telescopes.Band`) for a luminosity limit.

        ``luminosity`` is given at 3 GHz (:data:`PAPER_FREQUENCY`) and scaled to ``frequency``
        (default: the band centre) with ``spectral_index``; see :func:`reference_time`.
        """
        if band.rms_sqrt_time is None:
            raise PisoError(f"{band.telescope} band {band.name}: no sensitivity (rms_sqrt_time) in the "
                            "profile; give --ref-time and --ref-distance instead")
        freq = band.frequency if frequency is None else frequency
        t_ref = reference_time(band.rms_sqrt_time, freq, luminosity, snr, spectral_index, reference_distance)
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
