"""A search campaign: the same pointings over several epochs, several telescopes sharing one galaxy list.

* :mod:`piso.search.epochs`: epochs after the merger, fixed pointings scheduled again on each date.
* :mod:`piso.search.network`: several telescopes, each galaxy claimed by at most one.
* :mod:`piso.search.core`: both together (:func:`plan_search`) and the campaign summary.

Not to be confused with :mod:`piso.study` (``piso campaign``, the paper's simulation study).
"""

from .core import SearchResult, plan_search, search_summary
from .epochs import Epoch, campaign_targets, merger_time, parse_epochs, reobserve
from .network import TelescopeSpec, network_requests, parse_telescope, plan_network, prepare_network

__all__ = ["SearchResult", "plan_search", "search_summary", "Epoch", "campaign_targets", "merger_time",
           "parse_epochs", "reobserve", "TelescopeSpec", "network_requests", "parse_telescope", "plan_network",
           "prepare_network"]
