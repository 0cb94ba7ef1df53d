"""Process-wide settings that keep piso offline, applied without importing astropy early.

Importing :mod:`piso` does not import astropy: the IERS settings are applied the
moment ``astropy.utils.iers`` is first imported (by piso or anyone else), so
``piso --help`` stays fast and nothing can download in between.
"""

import functools
import importlib.abc
import importlib.util
import json
import os
import sys
from pathlib import Path

_IERS_MODULE = "astropy.utils.iers.iers"


def configure_offline():
    """Stop astropy from downloading anything at run time.

    IERS-A tables are not fetched (the bundled IERS-B/``astropy-iers-data``
    tables are used, with a warning-free fallback for dates past their end).
    """
    from astropy.utils import iers

    _set_iers_conf(iers)


def _set_iers_conf(iers):
    iers.conf.auto_download = False
    iers.conf.auto_max_age = None
    iers.conf.iers_degraded_accuracy = "warn"


class _Loader(importlib.abc.Loader):
    """Wraps the loader of ``astropy.utils.iers.iers``: sets the offline options right after it runs."""

    def __init__(self, loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        self._loader.exec_module(module)
        _set_iers_conf(module)


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name != _IERS_MODULE:
            return None
        sys.meta_path.remove(self)  # find the real spec, once
        try:
            spec = importlib.util.find_spec(name)
        finally:
            sys.meta_path.insert(0, self)
        if spec is None or spec.loader is None:
            return spec
        spec.loader = _Loader(spec.loader)
        return spec


def configure_offline_lazily():
    """Apply :func:`configure_offline` now if astropy's IERS module is loaded, else when it is."""
    if _IERS_MODULE in sys.modules:
        _set_iers_conf(sys.modules[_IERS_MODULE])
    elif not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())


def _cache_dir():
    """``$PISO_CACHE_DIR``, else ``$XDG_CACHE_HOME/piso`` (``~/.cache/piso``); ``PISO_CACHE_DIR=""`` turns caching off."""
    if "PISO_CACHE_DIR" in os.environ:
        return Path(os.environ["PISO_CACHE_DIR"]) if os.environ["PISO_CACHE_DIR"] else None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "piso"


@functools.cache
def fast_iers_table():
    """Load astropy's bundled IERS table from a binary copy (a few ms instead of ~1 s).

    astropy parses the IERS-A and IERS-B text files on first use of UT1 or polar
    motion. The parsed table is kept as a NumPy ``.npz`` (no pickle) in
    ``$XDG_CACHE_HOME/piso``, keyed on the astropy version and the two files' size
    and modification time, and installed as ``IERS_Auto``'s table; the values are
    the same. Nothing is done if astropy already holds a table, if downloads were
    switched back on, or if anything goes wrong (astropy then reads the text files).
    """
    try:
        import astropy
        import astropy.units as units_
        import numpy as np
        from astropy.table import MaskedColumn
        from astropy.utils import iers

        if iers.IERS_Auto.iers_table is not None or iers.conf.auto_download:
            return
        files = [Path(iers.IERS_A_FILE), Path(iers.IERS_B_FILE)]
        if any(Path(name).exists() for name in ("finals2000A.all",)):  # astropy prefers a local file
            return
        stats = [(str(f), f.stat().st_size, f.stat().st_mtime_ns) for f in files]
        key = json.dumps([astropy.__version__, stats, str(iers.conf.iers_degraded_accuracy)])
        import hashlib

        if _cache_dir() is None:
            return
        path = _cache_dir() / f"iers-{hashlib.sha1(key.encode()).hexdigest()[:16]}.npz"
        if path.is_file():
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["__meta__"]))
                units = meta.pop("__units__")
                cols = {}
                masked = set(meta.pop("__masked__"))
                meta.pop("__key__", None)
                for name in meta.pop("__names__"):
                    unit = units.get(name)
                    if name in masked:
                        cols[name] = MaskedColumn(z[name], mask=z[f"{name}.mask"], unit=unit)
                    else:
                        cols[name] = z[name] * units_.Unit(unit) if unit else z[name]
            iers.IERS_Auto.iers_table = iers.IERS_Auto(cols, meta=meta)
            return
        table = iers.IERS_Auto.open()
        _write_iers_cache(path, table, key)
    except Exception:  # the cache is only a speed-up
        return


def _write_iers_cache(path, table, key):
    import numpy as np
    from astropy.table import MaskedColumn

    arrays, units, masked = {}, {}, []
    for name in table.colnames:
        col = table[name]
        unit = getattr(col, "unit", None)
        if isinstance(col, MaskedColumn):
            masked.append(name)
            arrays[f"{name}.mask"] = np.asarray(col.mask)
            arrays[name] = np.asarray(col.data.data)
        else:
            arrays[name] = np.asarray(getattr(col, "value", col))
        if unit is not None:
            units[name] = unit.to_string()
    meta = {k: (v.item() if hasattr(v, "item") else v) for k, v in table.meta.items()}
    meta.update(__names__=list(table.colnames), __units__=units, __masked__=masked, __key__=key)
    arrays["__meta__"] = np.array(json.dumps(meta))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)
