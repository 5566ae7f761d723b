"""Campaigns: many runs of scenarios at once, swept, drawn at random or faulted, spread
over a Dask cluster and judged together. Reference: docs/campaigns.md."""
