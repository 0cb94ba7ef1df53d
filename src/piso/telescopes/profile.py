"""Telescope profiles: site, bands, pointing limits and antenna motion.

A profile is read from a small TOML (or YAML) file. The package ships profiles
for the VLA, MeerKAT, ATCA and uGMRT in ``piso/telescopes/data``; a user file of
the same schema can be given by path. Every number in the shipped profiles
carries a source tag from ``shared/reference/telescopes/FACTS.md``:
``[V]`` verified, ``[C]`` computed from verified inputs, ``[E]`` estimate,
``[R]`` recalled and unverified. :attr:`Telescope.unverified` lists the fields
whose tag contains ``E`` or ``R``.

Schema (all keys at top level unless stated; numbers take the default unit in
brackets, strings such as ``"40 deg/min"`` may carry any convertible unit)::

    name = "vla"                      # short name
    full_name = "..."
    latitude = 34.078749              # [deg], geodetic
    longitude = -107.617728           # [deg], east positive
    height = 2124                     # [m], ellipsoidal
    n_antennas = 27
    dish_diameter = 25                # [m]
    elevation_limit = 8               # [deg]
    hardware_elevation_limit = 8      # [deg], optional
    dec_min = -40                     # [deg], optional (default -90)
    dec_max = 90                      # [deg], optional (default +90)
    az_min = -85                      # [deg], azimuth N through E, incl. wrap
    az_max = 445                      # [deg]
    az_rate = "40 deg/min"            # [deg/s]
    el_rate = "20 deg/min"            # [deg/s]
    az_accel = 2.2                    # [deg/s2]
    el_accel = 2.2                    # [deg/s2]
    settle_time = 6                   # [s]
    sun_avoidance = 10                # [deg], optional (default 10)

    [sources]                         # optional: field -> "[tag] where from"
    az_rate = "[V4] SCHED stations_RDBE.dat"

    [bands.S]
    frequency = 3.0                   # [GHz], centre
    low = 2.0                         # [GHz]
    high = 4.0                        # [GHz]
    beam_model = "vla"                # a model name for piso.beams.get_beam
    rms_sqrt_time = 261               # [uJy s^(1/2)], optional
    setup_mhz = [5500, 9000]          # [MHz], optional: the correlator set-up the observatory's
                                      # tools take (ATCA CABB Freq-1/Freq-2)
    sources = { rms_sqrt_time = "[E] FACTS 1.3" }
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import astropy.units as u
import numpy as np
from astropy.coordinates import EarthLocation

from ..errors import PisoError
from ..units import parse_quantity

__all__ = ["Band", "Telescope", "get_telescope", "list_telescopes"]

RMS_SQRT_TIME_UNIT = u.uJy * u.s**0.5
"""Unit of :attr:`Band.rms_sqrt_time`, µJy s^½."""

_UNVERIFIED_TAG = re.compile(r"\[([^\]]*)\]")


def _is_unverified(source: str) -> bool:
    """True if the first bracketed tag of ``source`` contains an E or R tag."""
    match = _UNVERIFIED_TAG.search(source)
    if not match:
        return True  # untagged: treat as unverified
    tags = [t.strip() for t in re.split(r"[,;]", match.group(1))]
    return any(t.startswith(("E", "R")) for t in tags)


@dataclass(frozen=True)
class Band:
    """One receiver band of a telescope."""

    name: str
    """Band name as used on the command line, e.g. ``"S"`` or ``"B4"``."""

    frequency: u.Quantity
    """Centre frequency used for the primary beam and sensitivity."""

    low: u.Quantity
    """Lower edge of the band."""

    high: u.Quantity
    """Upper edge of the band."""

    beam_model: str
    """Model name passed to :func:`piso.beams.get_beam`."""

    rms_sqrt_time: u.Quantity | None = None
    """Continuum image rms times the square root of the on-source time
    (µJy s^½), i.e. σ(t) = rms_sqrt_time / √t. ``None`` if unknown."""

    sources: dict[str, str] = field(default_factory=dict)
    """Source tag of each field that has one, e.g. ``{"rms_sqrt_time": "[E] ..."}``."""

    setup_mhz: tuple[float, ...] | None = None
    """Correlator/IF centre frequencies (MHz) as the observatory's tools name them, e.g.
    ``(5500.0, 9000.0)`` for the ATCA 4 cm CABB set-up; ``None`` if the profile has none."""

    telescope: str = ""
    """Name of the telescope the band belongs to (for messages)."""

    @property
    def unverified(self) -> tuple[str, ...]:
        """Fields whose source tag is an estimate [E] or recalled [R]."""
        return tuple(k for k, v in self.sources.items() if _is_unverified(v))

    def beam(self, cutoff=0.1, **kwargs):
        """The band's primary beam at :attr:`frequency`.

        Parameters
        ----------
        cutoff : float
            Power level at which the beam is cut (0.1 is the paper's 10% point).
        **kwargs
            Passed to :func:`piso.beams.get_beam` (``fwhm``, ``path``).

        Returns
        -------
        piso.beams.PrimaryBeam
        """
        from ..beams import get_beam  # resolved lazily

        return get_beam(self.beam_model, self.frequency, cutoff=cutoff, **kwargs)

    def _need_rms(self):
        if self.rms_sqrt_time is None:
            raise PisoError(
                f"telescope {self.telescope!r} band {self.name!r}: no sensitivity figure "
                "(rms_sqrt_time) in the profile; give an integration time directly"
            )
        return self.rms_sqrt_time

    def rms(self, time) -> u.Quantity:
        """Thermal continuum rms after on-source time ``time``: σ = rms_sqrt_time/√t.

        Parameters
        ----------
        time : `~astropy.units.Quantity` or str
            On-source time (e.g. ``240 * u.s`` or ``"4 min"``).

        Returns
        -------
        `~astropy.units.Quantity`
            rms in µJy.
        """
        k = self._need_rms()
        t = parse_quantity(time, u.s, name="time")
        return (k / np.sqrt(t)).to(u.uJy)

    def time_to_rms(self, rms) -> u.Quantity:
        """On-source time needed to reach ``rms``: t = (rms_sqrt_time/σ)².

        With the VLA S-band figure (261 µJy s^½, an [E] estimate) an rms of
        16.8 µJy takes ~240 s, the paper's setting ("20 µJy in 240 s"; 20 µJy
        takes 170 s with this figure).

        Parameters
        ----------
        rms : `~astropy.units.Quantity` or str
            Target rms (e.g. ``20 * u.uJy``).

        Returns
        -------
        `~astropy.units.Quantity`
            Time in seconds.
        """
        k = self._need_rms()
        sigma = parse_quantity(rms, u.uJy, name="rms")
        return ((k / sigma) ** 2).to(u.s)


@dataclass(frozen=True)
class Telescope:
    """A telescope: site, receiver bands, pointing limits and antenna motion."""

    name: str
    """Short lower-case name, e.g. ``"vla"``."""

    full_name: str
    """Full name, e.g. ``"Karl G. Jansky Very Large Array"``."""

    location: EarthLocation
    """Array reference position (geodetic, WGS84)."""

    n_antennas: int
    """Number of antennas."""

    dish_diameter: u.Quantity
    """Dish diameter."""

    bands: dict[str, Band]
    """Receiver bands by name."""

    elevation_limit: u.Quantity
    """Lowest elevation used for observing (the scheduling horizon)."""

    az_min: u.Quantity
    """Lowest azimuth reachable (N through E, including the cable wrap)."""

    az_max: u.Quantity
    """Highest azimuth reachable (including the cable wrap)."""

    az_rate: u.Quantity
    """Azimuth slew rate."""

    el_rate: u.Quantity
    """Elevation slew rate."""

    az_accel: u.Quantity
    """Azimuth acceleration."""

    el_accel: u.Quantity
    """Elevation acceleration."""

    settle_time: u.Quantity
    """Time after a slew before data are good."""

    dec_min: u.Quantity = -90 * u.deg
    """Lowest declination observed in practice (the paper uses −40° for the VLA)."""

    dec_max: u.Quantity = 90 * u.deg
    """Highest declination observed in practice."""

    hardware_elevation_limit: u.Quantity | None = None
    """Mechanical elevation limit, if different from :attr:`elevation_limit`."""

    sun_avoidance: u.Quantity = 10 * u.deg
    """Smallest allowed angular distance from the Sun."""

    sources: dict[str, str] = field(default_factory=dict)
    """Source tag of each field, e.g. ``{"az_rate": "[V4] SCHED ..."}``."""

    @property
    def az_range(self) -> tuple[u.Quantity, u.Quantity]:
        """(:attr:`az_min`, :attr:`az_max`)."""
        return (self.az_min, self.az_max)

    @property
    def unverified(self) -> tuple[str, ...]:
        """Fields (``"bands.S.rms_sqrt_time"`` for band fields) tagged [E] or [R]."""
        out = [k for k, v in self.sources.items() if _is_unverified(v)]
        for name, band in self.bands.items():
            out += [f"bands.{name}.{k}" for k in band.unverified]
        return tuple(out)

    def band(self, name: str) -> Band:
        """The band called ``name`` (case-insensitive).

        Raises
        ------
        PisoError
            If the telescope has no such band; the message lists the bands.
        """
        for key, band in self.bands.items():
            if key.lower() == str(name).lower():
                return band
        raise PisoError(
            f"telescope {self.name!r} has no band {name!r}; bands are: {', '.join(self.bands)}"
        )

    def slew_model(self):
        """The :class:`piso.slew.SlewModel` of this telescope."""
        from ..slew import SlewModel

        return SlewModel.from_telescope(self)


# ----------------------------------------------------------------------------
# Reading profiles

def _data_dir():
    return resources.files("piso.telescopes").joinpath("data")

_TELESCOPE_FIELDS = {
    # key: (unit, required)
    "elevation_limit": (u.deg, True),
    "az_min": (u.deg, True),
    "az_max": (u.deg, True),
    "az_rate": (u.deg / u.s, True),
    "el_rate": (u.deg / u.s, True),
    "az_accel": (u.deg / u.s**2, True),
    "el_accel": (u.deg / u.s**2, True),
    "settle_time": (u.s, True),
    "dish_diameter": (u.m, True),
    "dec_min": (u.deg, False),
    "dec_max": (u.deg, False),
    "hardware_elevation_limit": (u.deg, False),
    "sun_avoidance": (u.deg, False),
}
_POSITIVE = {"az_rate", "el_rate", "az_accel", "el_accel", "dish_diameter"}


def list_telescopes() -> list[str]:
    """Names of the telescope profiles shipped with piso, sorted."""
    files = _data_dir().iterdir()
    return sorted(Path(f.name).stem for f in files if f.name.endswith(".toml"))


def _read_mapping(path: Path, text: str) -> dict:
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = tomllib.loads(text)
    except Exception as exc:  # tomllib.TOMLDecodeError, yaml.YAMLError
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise PisoError(f"{path}: cannot parse telescope profile: {msg}") from None
    if not isinstance(data, dict):
        raise PisoError(f"{path}: a telescope profile must be a table of fields")
    return data


def _quantity(data, key, unit, where, *, required=True, default=None):
    if key not in data or data[key] is None:
        if required:
            raise PisoError(f"{where}: missing field {key!r}")
        return default
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise PisoError(f"{where}: field {key!r} must be a number or a string with a unit")
    q = parse_quantity(value, unit, name=f"{where}: field {key!r}")
    if not np.isfinite(q.value):
        raise PisoError(f"{where}: field {key!r} is not finite")
    return q


def _string(data, key, where, *, required=True, default=""):
    if key not in data:
        if required:
            raise PisoError(f"{where}: missing field {key!r}")
        return default
    if not isinstance(data[key], str):
        raise PisoError(f"{where}: field {key!r} must be a string")
    return data[key]


def _sources(data, where):
    src = data.get("sources", {}) or {}
    if not isinstance(src, dict) or not all(isinstance(v, str) for v in src.values()):
        raise PisoError(f"{where}: field 'sources' must be a table of strings")
    return {str(k): v for k, v in src.items()}


def _band(name, data, where, telescope) -> Band:
    where = f"{where}: band {name!r}"
    if not isinstance(data, dict):
        raise PisoError(f"{where}: must be a table")
    freq = _quantity(data, "frequency", u.GHz, where)
    low = _quantity(data, "low", u.GHz, where)
    high = _quantity(data, "high", u.GHz, where)
    if not (0 < low <= freq <= high):
        raise PisoError(f"{where}: need 0 < low <= frequency <= high")
    rms = _quantity(data, "rms_sqrt_time", RMS_SQRT_TIME_UNIT, where, required=False)
    if rms is not None and rms.value <= 0:
        raise PisoError(f"{where}: field 'rms_sqrt_time' must be positive")
    setup = data.get("setup_mhz")
    if setup is not None:
        if (not isinstance(setup, list) or not setup
                or not all(isinstance(f, (int, float)) and not isinstance(f, bool) and f > 0 for f in setup)):
            raise PisoError(f"{where}: field 'setup_mhz' must be a list of positive numbers (MHz)")
        setup = tuple(float(f) for f in setup)
    return Band(
        name=str(name),
        setup_mhz=setup,
        frequency=freq,
        low=low,
        high=high,
        beam_model=_string(data, "beam_model", where),
        rms_sqrt_time=rms,
        sources=_sources(data, where),
        telescope=telescope,
    )


def _telescope_from_mapping(data: dict, where: str) -> Telescope:
    name = _string(data, "name", where)
    lat = _quantity(data, "latitude", u.deg, where)
    lon = _quantity(data, "longitude", u.deg, where)
    height = _quantity(data, "height", u.m, where)
    if abs(lat.value) > 90:
        raise PisoError(f"{where}: field 'latitude' must be within ±90 deg")
    n_ant = data.get("n_antennas")
    if isinstance(n_ant, bool) or not isinstance(n_ant, int) or n_ant < 1:
        raise PisoError(f"{where}: field 'n_antennas' must be a positive integer")
    kw = {}
    for key, (unit, required) in _TELESCOPE_FIELDS.items():
        q = _quantity(data, key, unit, where, required=required)
        if q is None:
            continue
        if key in _POSITIVE and q.value <= 0:
            raise PisoError(f"{where}: field {key!r} must be positive")
        kw[key] = q
    if kw["az_max"] - kw["az_min"] < 360 * u.deg:
        raise PisoError(f"{where}: fields 'az_min'..'az_max' must span at least 360 deg")
    if not (0 * u.deg <= kw["elevation_limit"] < 90 * u.deg):
        raise PisoError(f"{where}: field 'elevation_limit' must be in [0, 90) deg")
    if kw.get("dec_min", -90 * u.deg) >= kw.get("dec_max", 90 * u.deg):
        raise PisoError(f"{where}: field 'dec_min' must be below 'dec_max'")
    bands_data = data.get("bands")
    if not isinstance(bands_data, dict) or not bands_data:
        raise PisoError(f"{where}: missing field 'bands' (at least one [bands.NAME] table)")
    bands = {str(k): _band(k, v, where, name) for k, v in bands_data.items()}
    return Telescope(
        name=name,
        full_name=_string(data, "full_name", where, required=False, default=name),
        location=EarthLocation.from_geodetic(lon, lat, height),
        n_antennas=n_ant,
        bands=bands,
        sources=_sources(data, where),
        **kw,
    )


def read_telescope(path) -> Telescope:
    """Read a telescope profile from a TOML or YAML file.

    Raises
    ------
    PisoError
        If the file cannot be read or a field is missing or bad; the one-line
        message names the file and the field.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise PisoError(f"{path}: cannot read telescope profile ({exc.strerror})") from None
    return _telescope_from_mapping(_read_mapping(path, text), str(path))


def get_telescope(name_or_path) -> Telescope:
    """A telescope profile by name or from a file.

    Parameters
    ----------
    name_or_path : str, `~pathlib.Path` or `Telescope`
        ``"vla"``, ``"meerkat"``, ``"atca"`` or ``"ugmrt"`` (case-insensitive;
        see :func:`list_telescopes`), or the path of a TOML/YAML profile.
        A `Telescope` is returned unchanged.

    Returns
    -------
    Telescope

    Raises
    ------
    PisoError
        Unknown name, unreadable file, or a missing or bad field.
    """
    if isinstance(name_or_path, Telescope):
        return name_or_path
    text = str(name_or_path)
    key = text.strip().lower()
    if key in list_telescopes() and not Path(text).is_file():
        res = _data_dir().joinpath(f"{key}.toml")
        return _telescope_from_mapping(
            _read_mapping(Path(res.name), res.read_text(encoding="utf-8")), f"{key}.toml"
        )
    path = Path(text).expanduser()
    if path.is_file():
        return read_telescope(path)
    raise PisoError(
        f"unknown telescope {text!r}: give one of {', '.join(list_telescopes())} "
        "or the path of a TOML/YAML profile"
    )
