"""Verification campaigns: the TOML configuration (:mod:`~clgp_casadi.campaign.config`) and
running it on Dask or local processes (:mod:`~clgp_casadi.campaign.run`)."""
from __future__ import annotations

from clgp_casadi._lazy import lazy_exports

__all__ = ["load_config", "parse_config", "run_campaign", "write_outputs", "CampaignConfig", "CampaignResult"]
__getattr__, __dir__ = lazy_exports(__name__, {
    "load_config": ".config", "parse_config": ".config", "CampaignConfig": ".config",
    "run_campaign": ".run", "write_outputs": ".run", "CampaignResult": ".result",
})
