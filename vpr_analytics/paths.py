"""Where the package's data files are, found with importlib.resources (never relative to a checkout).

`sql/` and `data_schema/` sit at the repository's top level and are mapped into the
package at build time (setup.py) as `vpr_analytics.sql` and `vpr_analytics.data_schema`,
so a wheel carries them and an editable install finds the checkout's own folders. The
registry, the fusion units and the embedded sample are ordinary package data.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from .errors import VprError


def resource_path(package: str, *parts: str) -> Path:
    """The file or folder `parts` of `package` (the package itself without parts) on the filesystem."""
    try:
        where = files(package).joinpath(*parts)
    except ModuleNotFoundError:
        raise VprError(f"{package} is not installed: the package's data files are put in place when it is "
                       "installed (`pip install .`, or `make install` in a checkout)") from None
    if not isinstance(where, Path):
        raise VprError(f"{package} is installed inside an archive ({where}); install it unpacked "
                       "(pip install does) so its data files can be read")
    return where


PACKAGE_DIR = resource_path("vpr_analytics")
SQL_DIR = resource_path("vpr_analytics.sql")
SCHEMA_DIR = resource_path("vpr_analytics.data_schema")
SAMPLE_DIR = resource_path("vpr_analytics", "sample")
