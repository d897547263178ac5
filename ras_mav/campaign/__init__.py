"""Campaigns: many plans or flights from one spec, on the local pool or a Dask cluster.

spec (TOML -> CampaignSpec) -> cases (stable ids) -> a backend (pool | dask) running
execute.run_case per case -> results (Parquet dataset) -> report (HTML). Fly cases reach the
flight stack only through flight.py.
"""

from ras_mav.campaign.cases import Case, expand
from ras_mav.campaign.spec import CampaignSpec, load_spec

__all__ = ["CampaignSpec", "Case", "expand", "load_spec"]
