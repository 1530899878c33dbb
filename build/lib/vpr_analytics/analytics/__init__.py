"""Analyses over the lake: each returns tidy polars frames; display lives elsewhere."""
