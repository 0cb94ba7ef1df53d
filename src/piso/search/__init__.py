"""A search campaign: the same pointings over several epochs, several telescopes sharing one galaxy list.

* :mod:`piso.search.epochs`: epochs after the merger, fixed pointings scheduled again on each date.
* :mod:`piso.search.network`: several telescopes, each galaxy claimed by at most one.
* :mod:`piso.search.core`: both together (:func:`plan_search`) and the campaign summary.

Not to be confused with :mod:`piso.study` (``piso campaign``, the paper's simulation study).
"""

import importlib

#: Public name -> submodule. Imported on first use (PEP 562), so that ``piso plan`` with one
#: telescope, which needs only :func:`~piso.search.network.parse_telescope`, does not import
#: the campaign machinery (and through it astropy.coordinates) before it needs it.
_WHERE = {
    "SearchResult": "core", "plan_search": "core", "search_summary": "core",
    "Epoch": "epochs", "campaign_targets": "epochs", "merger_time": "epochs", "parse_epochs": "epochs",
    "reobserve": "epochs",
    "TelescopeSpec": "network", "network_requests": "network", "parse_telescope": "network",
    "plan_network": "network", "prepare_network": "network",
}

__all__ = list(_WHERE)


def __getattr__(name):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
