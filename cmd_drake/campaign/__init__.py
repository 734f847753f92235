"""Campaigns: many seeded runs of one base scenario, each with its own draws.

A campaign spec (YAML, ``diagrams/campaigns/*.yaml``; `spec`) names a base
scenario and what varies per run: initial-state ranges, parameter mismatch
between the plant and the model-based parts, any scalar scenario field,
sensor faults with random timing, the sensor seed, and the success
criterion.  Run ``k`` is drawn from ``(campaign seed, k)`` alone (`draws`,
numpy ``SeedSequence``), so it can be rerun on its own.

The rooms:

``spec``
    The typed spec and its loading (one-line `CampaignError` naming the field).
``draws``
    Pure: the per-run draws, the run's `Scenario`, and the run's status from
    its summary (ok / fell / limit_violated).
``store``
    The output folder: the identity file, the JSON-lines ledger (one record
    per finished run, flushed as it finishes), the lock, the Parquet export.
``execute``
    One run in a worker (`execute_run`) and the engines: a local process pool
    (default) or a Dask ``distributed`` cluster; progress; worker recycling.
``report``
    ``report.md`` and its plots (Wilson interval, distributions, the
    lean x velocity plane, the worst runs with their ``--only`` commands).
``command``
    The ``cmd-drake campaign`` subcommand.
"""

from cmd_drake.campaign.spec import CampaignError, CampaignSpec, load_campaign

__all__ = ["CampaignError", "CampaignSpec", "load_campaign"]
