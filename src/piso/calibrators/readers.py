"""Readers for the real calibrator lists (see ``piso/data/calibrators/README.md``).

Every reader returns a list of :class:`Calibrator` records (J2000/ICRS degrees).
Paths may be gzipped (``.gz``); without a path the bundled copy is read.

* :func:`read_vla_list` -- NRAO VLA Calibrator List: per band (P L C X U K Q) the
  quality codes for the A/B/C/D configurations, the approximate flux density and the
  UVMIN/UVMAX restrictions (fixed-width columns: a lone number is assigned by where it
  ends, not by its rank).
* :func:`read_katpoint_csv` / :func:`read_meerkat_catalogues` -- MeerKAT (astrokat)
  katpoint catalogues, with tags and the katpoint flux model where given.
* :func:`read_atca_list` -- ATCA calibrator list (positions only).
* :func:`read_sched_catalog` -- SCHED-format VLBI catalogues (ICRF3 with RFC fluxes,
  RFC 2015a), with (GHz, total Jy, unresolved Jy) flux triplets.
"""

from __future__ import annotations

import gzip
import math
import re
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import PisoError

__all__ = ["Calibrator", "VLABand", "VLA_BAND_GHZ", "data_path", "j2000_name", "read_vla_list",
           "read_katpoint_csv", "read_meerkat_catalogues", "read_atca_list", "read_sched_catalog",
           "katpoint_flux", "parse_sexagesimal"]

#: Nominal frequencies of the VLA list's band letters (GHz): 90 cm, 20 cm, 6 cm, 3.7 cm,
#: 2 cm, 1.3 cm, 0.7 cm (the wavelengths the list gives, c / lambda).
VLA_BAND_GHZ = {"P": 0.333, "L": 1.5, "C": 5.0, "X": 8.1, "U": 15.0, "K": 23.1, "Q": 42.8}

CONFIGS = ("A", "B", "C", "D")


@dataclass(frozen=True)
class VLABand:
    """One band line of the VLA Calibrator List."""

    letter: str
    """P, L, C, X, U, K or Q."""
    codes: dict
    """Quality code per configuration ``{"A": "P", ...}`` (upper case; a missing code is absent)."""
    flux_jy: float | None
    """Approximate flux density (Jy), None if blank."""
    uvmin_kl: float | None = None
    uvmax_kl: float | None = None


@dataclass(frozen=True)
class Calibrator:
    """A calibrator from one of the lists."""

    name: str
    """Name used in schedules (J2000 ``Jhhmm+ddmm`` for the VLA list, the list's own otherwise)."""
    ra_deg: float
    dec_deg: float
    catalog: str
    """``vla``, ``meerkat``, ``atca``, ``icrf3``, ``rfc2015a``."""
    aliases: tuple = ()
    """Other names (IAU B1950-style name, 3C name, ...)."""
    position_code: str = ""
    """VLA PC (A < 2 mas, B 2-10 mas, C 10-150 mas, T > 150 mas); ``V`` for VLBI lists."""
    bands: dict = field(default_factory=dict)
    """VLA list: ``{letter: VLABand}``."""
    tags: tuple = ()
    """katpoint tags (``gaincal``, ``bpcal``, ``fluxcal``...)."""
    flux_model: tuple | None = None
    """katpoint model ``(fmin_mhz, fmax_mhz, a, b, c, d[, e, f])``."""
    fluxes: tuple = ()
    """VLBI lists: ``((GHz, total Jy, unresolved Jy), ...)``; negative = upper limit."""
    source_file: str = ""

    def names(self):
        return (self.name,) + tuple(self.aliases)

    def matches(self, name):
        key = _norm(name)
        return any(_norm(n) == key for n in self.names())


def _norm(name):
    s = str(name).strip().upper().replace(" ", "").replace("_", "")
    if s.startswith("PKS"):
        s = s[3:]
    return s


def data_path(name):
    """Path of a bundled calibrator file (``piso/data/calibrators/NAME``)."""
    return Path(str(resources.files("piso") / "data" / "calibrators" / name))


def _read_text(path):
    path = Path(path)
    if not path.is_file():
        raise PisoError(f"{path}: no such calibrator list")
    raw = path.read_bytes()
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    return raw.decode("ascii", errors="replace")


def parse_sexagesimal(text, hours=False):
    """``hh:mm:ss.s`` / ``-dd:mm:ss`` / ``13h31m08.3s`` / ``30d30'32.9"`` -> degrees."""
    s = str(text).strip()
    sign = -1.0 if s.startswith("-") else 1.0
    parts = [p for p in re.split(r"[:hdms'\"\s]+", s.lstrip("+-")) if p]
    if not 1 <= len(parts) <= 3:
        raise PisoError(f"cannot read {text!r} as a sexagesimal angle")
    vals = [float(p) for p in parts] + [0.0] * (3 - len(parts))
    deg = vals[0] + vals[1] / 60.0 + vals[2] / 3600.0
    return sign * deg * (15.0 if hours else 1.0)


def j2000_name(ra_deg, dec_deg):
    """``Jhhmm+ddmm`` (truncated, as the VLA/IAU J-names are), e.g. 3C286 -> ``J1331+3030``."""
    ra_min = int(math.floor((ra_deg % 360.0) / 15.0 * 60.0 + 1e-9))
    dmin = int(math.floor(abs(dec_deg) * 60.0 + 1e-9))
    sign = "-" if dec_deg < 0 else "+"
    return f"J{ra_min // 60:02d}{ra_min % 60:02d}{sign}{dmin // 60:02d}{dmin % 60:02d}"


# ---------------------------------------------------------------------------------------
# VLA Calibrator List

_VLA_HEAD = re.compile(
    r"^(?P<iau>\d{4}[+-]\d{3})\s+J2000\s+(?P<pc>[A-Z])\s+(?P<ra>\d+h\d+m[\d.]+s)\s+"
    r"(?P<dec>-?\d+d\d+'[\d.]+\")\s*(?P<rest>.*)$")
_VLA_BAND = re.compile(r"^\s*(?P<wl>\d*\.?\d+cm)\s+(?P<letter>[PLCXUKQ])\s")
_SURVEYS = frozenset({"JVAS", "CJ2", "VERA", "VLBA", "VCS", "VLBA-CAL", "USNO", "CLASS"})
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)")
#: Character positions (0-based end index, exclusive) that split the three number
#: columns of a band line: FLUX ends at 27-31, UVMIN at 41-44, UVMAX at 54-56 in both
#: NRAO snapshots, so a number ending before 36 is the flux, before 49 UVMIN, else UVMAX.
_FLUX_END, _UVMIN_END = 36, 49


def _band_of_wavelength(cm):
    """Band letter of a wavelength label. The label decides, not the letter: one entry
    (1657+570) has a `` 20cm    X`` line, an L-band line with a wrong letter; the X lines
    are labelled 3.7cm, 3.6cm or 4cm."""
    for top, letter in ((0.8, "Q"), (1.6, "K"), (2.5, "U"), (4.5, "X"), (8.0, "C"), (30.0, "L")):
        if cm <= top:
            return letter
    return "P"


def _vla_band_line(line):
    m = _VLA_BAND.match(line)
    letter = _band_of_wavelength(float(m.group("wl")[:-2]))
    body = line.replace("visplot", " " * 7)  # web-link remnant: keep the columns in place
    codes = {}
    for cfg, col in zip(CONFIGS, (12, 14, 16, 18)):
        ch = body[col] if col < len(body) else " "
        if ch.strip():
            codes[cfg] = ch.upper()  # the list has a few lower-case codes ("S S S s")
    flux = uvmin = uvmax = None
    for tok in _NUMBER.finditer(body, 20):
        end, value = tok.end(), float(tok.group())
        if end <= _FLUX_END and flux is None:
            flux = value
        elif end <= _UVMIN_END and end > _FLUX_END:
            uvmin = value
        elif end > _UVMIN_END:
            uvmax = value
    return VLABand(letter, codes, flux, uvmin, uvmax)


def read_vla_list(path=None):
    """Read the NRAO VLA Calibrator List.

    Parameters
    ----------
    path : str or Path, optional
        The list (either NRAO snapshot; may be gzipped). Default: the bundled copy of
        ``vla_calibrator_list.txt`` (eovsa snapshot, ~2015, 1865 entries).

    Returns
    -------
    list of Calibrator
        In file order. ``name`` is the J2000 J-name computed from the position
        (e.g. ``J1331+3030``); ``aliases`` holds the list's IAU name (``1331+305``) and
        ALT.NAME if any (``3C286``). Four IAU names occur twice in NRAO's list with
        different positions: key on name and position.
    """
    path = data_path("vla_calibrator_list.txt.gz") if path is None else Path(path)
    out = []
    cur = None
    bands = {}

    def flush():
        if cur is not None:
            out.append(Calibrator(bands=dict(bands), **cur))

    for line in _read_text(path).splitlines():
        m = _VLA_HEAD.match(line)
        if m:
            flush()
            bands = {}
            ra = parse_sexagesimal(m.group("ra"), hours=True)
            dec = parse_sexagesimal(m.group("dec"))
            rest = [r for r in m.group("rest").split() if r != "visplot"]
            # POS.REF is a month+year (Aug01); ALT.NAME a survey tag or a source name
            alt = [r for r in rest if not re.fullmatch(r"[A-Z][a-z]{2}\d{2}", r)]
            aliases = (m.group("iau"),) + tuple(a for a in alt if a not in _SURVEYS)
            cur = dict(name=j2000_name(ra, dec), ra_deg=ra, dec_deg=dec, catalog="vla",
                       aliases=aliases, position_code=m.group("pc"), source_file=path.name)
            continue
        if cur is not None and _VLA_BAND.match(line):
            b = _vla_band_line(line)
            bands[b.letter] = b
    flush()
    if not out:
        raise PisoError(f"{path}: no J2000 entries found; not a VLA Calibrator List")
    return out


# ---------------------------------------------------------------------------------------
# katpoint CSV (MeerKAT / astrokat) and the ATCA list

def _split_outside_parens(line):
    parts, depth, cur = [], 0, []
    for ch in line:
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    parts.append("".join(cur))
    return [p.strip() for p in parts]


def read_katpoint_csv(path, catalog="meerkat"):
    """Read a katpoint catalogue: ``names, radec tags, ra, dec[, (model)]`` per line.

    ``#`` lines are comments. Returns `Calibrator` records; the first name (``*`` removed)
    is the name, the others (``|``-separated) aliases.
    """
    path = Path(path)
    out = []
    for line in _read_text(path).splitlines():
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = _split_outside_parens(s)
        parts = [p for p in parts if p != ""] if len(parts) > 4 and not parts[-1] else parts
        if len(parts) < 4:
            raise PisoError(f"{path}: cannot read catalogue line {line!r}")
        names = [n.strip().lstrip("*").strip() for n in parts[0].split("|") if n.strip()]
        tags = parts[1].split()
        if not tags or tags[0] != "radec":
            continue  # azel / special bodies are not calibrators at fixed positions
        model = None
        if len(parts) > 4 and parts[4].startswith("("):
            nums = parts[4].strip("() ").split()
            if nums:
                model = tuple(float(x) for x in nums)
        out.append(Calibrator(
            name=names[0], ra_deg=parse_sexagesimal(parts[2], hours=True),
            dec_deg=parse_sexagesimal(parts[3]), catalog=catalog, aliases=tuple(names[1:]),
            tags=tuple(tags[1:]), flux_model=model, source_file=path.name))
    return out


MEERKAT_FILES = {
    "L": ("Lband-gain-calibrators.csv", "Lband-bandpass-calibrators.csv", "Lband-flux-calibrators.csv"),
    "UHF": ("Uband-gain-calibrators.csv", "Uband-flux-calibrators.csv"),
}


def read_meerkat_catalogues(band="L", folder=None):
    """The astrokat catalogues of a MeerKAT band (``L`` or ``UHF``; ``S`` uses L, see
    :mod:`piso.calibrators.select`), merged by name (tags united)."""
    key = "UHF" if str(band).upper() in ("UHF", "U") else "L"
    folder = data_path("meerkat") if folder is None else Path(folder)
    merged = {}
    for fname in MEERKAT_FILES[key]:
        for c in read_katpoint_csv(folder / fname, catalog="meerkat"):
            if c.name in merged:
                old = merged[c.name]
                tags = tuple(dict.fromkeys(old.tags + c.tags))
                merged[c.name] = Calibrator(**{**old.__dict__, "tags": tags,
                                               "flux_model": old.flux_model or c.flux_model})
            else:
                merged[c.name] = c
    return list(merged.values())


def read_atca_list(path=None):
    """The ATCA calibrator list (positions only, 1206 sources, dumped 2011-10-10)."""
    path = data_path("atca_calibrators.csv") if path is None else Path(path)
    return [Calibrator(**{**c.__dict__, "catalog": "atca"})
            for c in read_katpoint_csv(path, catalog="atca")]


def katpoint_flux(model, freq_mhz):
    """Flux density (Jy) of a katpoint model at ``freq_mhz``; NaN outside its range.

    log10(S/Jy) = a + b x + c x^2 + d x^3 + e exp(f x), x = log10(nu/MHz).
    """
    if not model or len(model) < 3:
        return float("nan")
    fmin, fmax, *c = model
    c = list(c) + [0.0] * (6 - len(c))
    if not fmin <= freq_mhz <= fmax:
        return float("nan")
    x = math.log10(freq_mhz)
    return 10.0 ** (c[0] + c[1] * x + c[2] * x * x + c[3] * x ** 3 + c[4] * math.exp(c[5] * x))


# ---------------------------------------------------------------------------------------
# SCHED catalogues (ICRF3 + RFC fluxes, RFC 2015a)

_QUOTED = re.compile(r"'[^']*'|\"[^\"]*\"")
_KEY = re.compile(r"\b([A-Za-z]+)\s*=")


def read_sched_catalog(path=None, catalog=None):
    """Read a SCHED source catalogue (``sources_allfreq_2024a.icrf3``, ``rfc_2015a_cat.key``).

    Records are ``KEY=value`` text ended by ``/`` (outside quotes: remarks contain
    "X/S"). Returns `Calibrator` records with ``fluxes`` ((GHz, total, unresolved), ...).
    """
    path = data_path("sources_allfreq_2024a.icrf3.gz") if path is None else Path(path)
    if catalog is None:
        catalog = "icrf3" if "icrf3" in path.name else "rfc2015a" if "rfc" in path.name else "sched"
    out, buf = [], []
    for line in _read_text(path).splitlines():
        s = line.strip()
        if not s or s.startswith("!"):
            continue
        buf.append(s)
        if _QUOTED.sub("", s).rstrip().endswith("/"):
            rec = _sched_record(" ".join(buf))
            buf = []
            if rec is not None:
                out.append(Calibrator(catalog=catalog, source_file=path.name, position_code="V", **rec))
    return out


def _sched_record(text):
    body = _QUOTED.sub(lambda m: m.group(0).replace("=", " "), text)
    keys = [(m.group(1).upper(), m.start(), m.end()) for m in _KEY.finditer(body)]
    vals = {}
    for i, (k, _, e) in enumerate(keys):
        stop = keys[i + 1][1] if i + 1 < len(keys) else len(body)
        vals.setdefault(k, body[e:stop].strip().rstrip("/").strip())
    if "SOURCE" not in vals or "RA" not in vals or "DEC" not in vals:
        return None
    names = [n.strip("'\" ") for n in re.findall(r"'[^']*'|\"[^\"]*\"", vals["SOURCE"])]
    nums = [float(x) for x in _NUMBER.findall(vals.get("FLUX", ""))]
    fluxes = tuple(tuple(nums[i:i + 3]) for i in range(0, len(nums) - len(nums) % 3, 3))
    ra = parse_sexagesimal(vals["RA"].split()[0], hours=True)
    dec = parse_sexagesimal(vals["DEC"].split()[0])
    # prefer the J-name as the name
    jn = [n for n in names if re.fullmatch(r"J\d{4}[+-]\d{4}", n)]
    name = jn[0] if jn else names[0]
    return dict(name=name, ra_deg=ra, dec_deg=dec, aliases=tuple(n for n in names if n != name),
                fluxes=fluxes)


def vlbi_flux(cal, freq_ghz, which="total"):
    """Flux density (Jy) of a VLBI-list source at ``freq_ghz``: log-log interpolation of
    its measured triplets (nearest one outside their range; upper limits ignored)."""
    col = 1 if which == "total" else 2
    pts = sorted((f[0], f[col]) for f in cal.fluxes if f[col] > 0)
    if not pts:
        return float("nan")
    fr = np.log10([p[0] for p in pts])
    s = np.log10([p[1] for p in pts])
    return float(10 ** np.interp(math.log10(freq_ghz), fr, s))


def _parse(kind, key=""):
    """The records of a bundled list, parsed from its text."""
    if kind == "vla":
        return tuple(read_vla_list())
    if kind == "meerkat":
        return tuple(read_meerkat_catalogues(key))
    if kind == "atca":
        return tuple(read_atca_list())
    if kind == "icrf3":
        return tuple(read_sched_catalog())
    raise KeyError(kind)


def _bundled_files(kind, key=""):
    if kind == "vla":
        return [data_path("vla_calibrator_list.txt.gz")]
    if kind == "meerkat":
        k = "UHF" if str(key).upper() in ("UHF", "U") else "L"
        return [data_path("meerkat") / f for f in MEERKAT_FILES[k]]
    if kind == "atca":
        return [data_path("atca_calibrators.csv")]
    if kind == "icrf3":
        return [data_path("sources_allfreq_2024a.icrf3.gz")]
    raise KeyError(kind)


#: Fields of :class:`Calibrator` in the order the cache stores them.
_FIELDS = ("name", "ra_deg", "dec_deg", "catalog", "aliases", "position_code", "bands", "tags",
           "flux_model", "fluxes", "source_file")


def _to_plain(c):
    """A record as JSON values (``bands`` as ``[letter, codes, flux, uvmin, uvmax]`` lists)."""
    bands = [[b.letter, b.codes, b.flux_jy, b.uvmin_kl, b.uvmax_kl] for b in c.bands.values()]
    return [c.name, c.ra_deg, c.dec_deg, c.catalog, list(c.aliases), c.position_code, bands,
            list(c.tags), None if c.flux_model is None else list(c.flux_model),
            [list(f) for f in c.fluxes], c.source_file]


def _from_plain(row):
    name, ra, dec, catalog, aliases, pc, bands, tags, model, fluxes, source = row
    return Calibrator(name=name, ra_deg=ra, dec_deg=dec, catalog=catalog, aliases=tuple(aliases),
                      position_code=pc, bands={b[0]: VLABand(*b) for b in bands}, tags=tuple(tags),
                      flux_model=None if model is None else tuple(model),
                      fluxes=tuple(tuple(f) for f in fluxes), source_file=source)


def _cache_path(kind, key=""):
    """Cache file of a bundled list, named by a hash of the list's files and of this reader's
    source (a new list or a changed reader makes a new file); None if caching is off."""
    import hashlib

    from .._config import _cache_dir

    folder = _cache_dir()
    if folder is None:
        return None
    h = hashlib.sha256(repr((kind, key, _FIELDS)).encode())
    h.update(Path(__file__).read_bytes())
    for f in _bundled_files(kind, key):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return folder / f"calibrators-{kind}{'-' + key if key else ''}-{h.hexdigest()[:20]}.json"


@lru_cache(maxsize=None)
def _cached(kind, key=""):
    """The records of a bundled list, parsed once per process and kept as JSON in the piso
    cache folder (``$PISO_CACHE_DIR`` or ``~/.cache/piso``; ``PISO_CACHE_DIR=""``: off).

    Reading the JSON (~20 ms for the 4588 ICRF3 sources) replaces parsing the text
    (~0.4 s); the records are equal (floats survive JSON exactly). The cache is only a
    speed-up: an unreadable, foreign or unwritable cache file falls back to parsing.
    """
    import json
    import os

    try:
        path = _cache_path(kind, key)
    except OSError:
        path = None
    if path is not None and path.is_file():
        try:
            doc = json.loads(path.read_text())
            if doc.get("fields") == list(_FIELDS):
                return tuple(_from_plain(r) for r in doc["records"])
        except (OSError, ValueError, TypeError, KeyError, AttributeError):
            pass
    records = _parse(kind, key)
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            tmp.write_text(json.dumps({"fields": list(_FIELDS), "records": [_to_plain(c) for c in records]}))
            os.replace(tmp, path)
        except OSError:
            pass
    return records
