"""Running an analysis: compute it (vpr_analytics.analytics) and store what it found (results.py).

Each `run_*` function here is what one `vpr` command does before it prints: the command
(vpr_analytics/cli/) and `vpr pipeline` (vpr_analytics/pipeline.py) both call it, so a
result table holds the same rows however the analysis was started. Besides its own
result tables an analysis stores what the report shows of it (PR curves, comparisons,
pairs), so the report reads only stored results (vpr_analytics/report/data.py).

Warnings of the analyses (undefined metrics, top-K bounds) are returned as `notes`.
"""
