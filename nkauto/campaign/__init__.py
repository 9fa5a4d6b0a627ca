"""Fault campaigns: many seeded dry runs of one mission, in parallel, resumable.

- :mod:`.runs`: what one run is (index, seed, fault) and how a worker executes it;
- :mod:`.store`: the SQLite file that results go to as they finish;
- :mod:`.execute`: local process pool, or a Dask cluster;
- :mod:`.summary`: success per fault kind, recovery times, strategies, tree coverage.
"""
from nkauto.campaign.execute import run_campaign
from nkauto.campaign.runs import RunSpec, plan_runs, run_one
from nkauto.campaign.store import CampaignStore
from nkauto.campaign.summary import CampaignSummary, summarise

__all__ = ["CampaignStore", "CampaignSummary", "RunSpec", "plan_runs", "run_campaign", "run_one", "summarise"]
