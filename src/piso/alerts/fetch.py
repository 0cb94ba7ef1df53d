"""Sky maps by URL or by GraceDB superevent id, through a download cache.

``piso plan https://.../bayestar.multiorder.fits`` and ``piso plan S230518h`` resolve
their sky-map argument with :func:`resolve_skymap` to a local file before planning.
A superevent id is looked up with the ``ligo-gracedb`` client (imported only then):
the newest multi-order sky map in the superevent's log, i.e. the one its latest
notice names, by its versioned file name (``bayestar.multiorder.fits,1``), so a
cached copy never goes stale. Downloads go to ``$PISO_CACHE_DIR`` (default
``$XDG_CACHE_HOME/piso`` or ``~/.cache/piso``), folder ``skymaps/``; a file is
downloaded once, checked to be FITS, and written atomically.

This is the only place piso downloads anything, and only when given a URL or id.
"""

import hashlib
import os
import re
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

from ..errors import PisoError

__all__ = ["resolve_skymap", "download", "cache_dir", "is_url", "is_superevent_id", "superevent_skymap_url",
           "GRACEDB_API"]

GRACEDB_API = "https://gracedb.ligo.org/api/"
"""The public GraceDB server (``$PISO_GRACEDB_URL`` overrides, e.g. the playground)."""

_SUPEREVENT = re.compile(r"^[MT]?S\d{6}[a-z]{1,3}$")
_FITS = (b"SIMPLE  =", b"\x1f\x8b")  # FITS, or gzip-compressed FITS


def is_url(text) -> bool:
    return str(text).lower().startswith(("https://", "http://"))


def is_superevent_id(text) -> bool:
    """A GraceDB superevent id (``S230518h``, ``MS181101ab``, ``TS...``) that is not a local file."""
    return bool(_SUPEREVENT.match(str(text))) and not Path(str(text)).exists()


def cache_dir() -> Path:
    """The download cache: ``$PISO_CACHE_DIR``, else ``$XDG_CACHE_HOME/piso``, else ``~/.cache/piso``."""
    env = os.environ.get("PISO_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "piso"


def _cache_path(url, cache):
    name = urllib.parse.unquote(Path(urllib.parse.urlparse(url).path).name) or "skymap.fits"
    name = re.sub(r"[^A-Za-z0-9._,-]+", "_", name)
    return Path(cache) / "skymaps" / f"{hashlib.sha256(url.encode()).hexdigest()[:12]}-{name}"


def download(url, *, cache=None, timeout=60.0):
    """The local copy of the sky map at ``url``, downloaded once into the cache.

    Raises
    ------
    PisoError
        If it cannot be downloaded, or is not a FITS file (nothing is cached then).
    """
    import logging

    path = _cache_path(url, cache_dir() if cache is None else cache)
    if path.exists():
        logging.getLogger("piso.alerts").info("sky map %s from the cache (%s)", url, path)
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    request = urllib.request.Request(url, headers={"User-Agent": "piso"})
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            data = response.read()
    except urllib.error.HTTPError as exc:
        raise PisoError(f"{url}: download failed: HTTP {exc.code} {exc.reason}") from None
    except (urllib.error.URLError, OSError) as exc:
        reason = getattr(exc, "reason", exc)
        raise PisoError(f"{url}: download failed: {reason}") from None
    if not data.startswith(_FITS):
        raise PisoError(f"{url}: not a FITS sky map (starts with {data[:20]!r})")
    from ..fileio import write_files

    write_files({path: data}, force=True)
    return path


def superevent_skymap_url(superevent_id, client=None, service_url=None):
    """URL of the newest multi-order sky map of a GraceDB superevent (versioned file name).

    Parameters
    ----------
    superevent_id : str
    client : `ligo.gracedb.rest.GraceDb`, optional
        Default: an unauthenticated client of ``service_url``.
    service_url : str, optional
        Default ``$PISO_GRACEDB_URL`` or :data:`GRACEDB_API`.
    """
    if client is None:
        try:
            from ligo.gracedb.rest import GraceDb
        except ModuleNotFoundError:
            raise PisoError(f"{superevent_id}: looking up a superevent needs ligo-gracedb "
                            "(pip install 'piso[alerts]')") from None
        client = GraceDb(service_url=service_url or os.environ.get("PISO_GRACEDB_URL", GRACEDB_API),
                         force_noauth=True)
    try:
        logs = client.logs(superevent_id).json().get("log", [])
    except Exception as exc:  # HTTPError, connection errors: one line
        status = getattr(getattr(exc, "response", None), "status_code", None)
        text = f"HTTP {status}" if status else f"{type(exc).__name__}: {exc}"
        raise PisoError(f"{superevent_id}: GraceDB look-up failed ({text})") from None
    maps = [e for e in logs if str(e.get("filename", "")).endswith(".multiorder.fits")]
    if not maps:
        raise PisoError(f"{superevent_id}: GraceDB lists no multi-order sky map for this superevent")
    newest = max(maps, key=lambda e: int(e.get("N", 0)))  # log numbers count up in time
    if newest.get("file_version") is None:
        if newest.get("file"):
            return newest["file"]
        raise PisoError(f"{superevent_id}: GraceDB log entry {newest.get('N')} has no file version")
    name = f"{newest['filename']},{newest['file_version']}"
    template = client.templates["superevent-file-detail-template"]
    return template.format(superevent_id=superevent_id, file_name=urllib.parse.quote(name, safe=","))


def resolve_skymap(text, *, cache=None):
    """A local sky-map path for ``text``: a file (unchanged), an http(s) URL or a superevent id."""
    if text is None:
        return None
    if is_url(text):
        return str(download(str(text), cache=cache))
    if is_superevent_id(text):
        return str(download(superevent_skymap_url(str(text)), cache=cache))
    return text
