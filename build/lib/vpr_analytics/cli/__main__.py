"""`python -m vpr_analytics.cli` runs the `vpr` command."""

from .main import main

main()
