"""vpr_analytics: analytics for ensembles of Visual Place Recognition techniques."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("vpr-analytics")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"
