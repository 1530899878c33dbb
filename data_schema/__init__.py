"""One `.toml` declaration per lake table; installed as the package `vpr_analytics.data_schema` (see setup.py)."""
