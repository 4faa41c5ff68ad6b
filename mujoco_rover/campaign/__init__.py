"""Fault campaigns (issue 20): many runs from one spec, on local cores or a Dask cluster.

``spec`` parses and expands the TOML grid, ``ledger`` keeps every finished run in
``DIR/campaign.sqlite``, ``execute`` runs the campaign through Dask (docs/campaigns.md).
"""
