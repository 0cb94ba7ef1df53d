"""Files that never clobber what a user made: atomic writes, JSON-ready values."""

import math
import os
import tempfile
from pathlib import Path

import astropy.units as u
import numpy as np

from .errors import PisoError

__all__ = ["write_files", "to_plain"]


def write_files(texts, *, force=False):
    """Write ``{path: text or bytes}`` atomically (temp file in the same folder, then ``os.replace``).

    Every path is checked before anything is written, so a refused export writes nothing.

    Returns
    -------
    list of `~pathlib.Path`
        The files written, in the order given.

    Raises
    ------
    PisoError
        If a file exists and ``force`` is false, or its folder does not exist.
    """
    paths = [Path(p) for p in texts]
    for path in paths:
        if path.exists() and not force:
            raise PisoError(f"{path} exists; use --force to overwrite")
        if not path.parent.is_dir():
            raise PisoError(f"folder {path.parent} does not exist (for {path})")
    umask = os.umask(0)
    os.umask(umask)
    for path, text in zip(paths, texts.values()):
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            binary = isinstance(text, (bytes, bytearray))
            with (os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding="utf-8", newline="\n")) as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual mode
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    return paths


def to_plain(value):
    """A JSON-ready Python value."""
    if isinstance(value, np.ma.core.MaskedConstant) or value is None:
        return None
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode()
    if isinstance(value, u.Quantity):
        return to_plain(value.value)
    if isinstance(value, np.ndarray):
        return [to_plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, (str, int, float, bool)):
        return value
    return str(value)
