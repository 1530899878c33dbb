"""Packaging beyond pyproject.toml: the top-level data folders mapped into the package.

`sql/` (one `.sql` file per statistic, in family folders) and `data_schema/` (one `.toml`
per lake table) stay at the repository's top level, where they are read and reviewed, and
are installed as the packages `vpr_analytics.sql` and `vpr_analytics.data_schema`; the code
finds them with importlib.resources (vpr_analytics/paths.py), in a wheel and in an editable
install alike. Every family folder is listed here, so a new one is packaged without an edit.
"""

from pathlib import Path

from setuptools import find_packages, setup

ROOT = Path(__file__).resolve().parent
MAPPED = {"sql": ("vpr_analytics.sql", ["*.sql"]), "data_schema": ("vpr_analytics.data_schema", ["*.toml"])}

packages = find_packages(include=["vpr_analytics", "vpr_analytics.*"])
package_dir: dict[str, str] = {}
package_data: dict[str, list[str]] = {
    "vpr_analytics": ["*.toml", "sample/*"],
    "vpr_analytics.datasets": ["*.toml"],
}
for folder, (package, patterns) in MAPPED.items():
    top = ROOT / folder
    for sub in sorted(p for p in [top, *top.rglob("*")] if p.is_dir() and p.name != "__pycache__"):
        name = ".".join([package, *sub.relative_to(top).parts])
        packages.append(name)
        package_dir[name] = sub.relative_to(ROOT).as_posix()
        package_data[name] = patterns

setup(packages=packages, package_dir=package_dir, package_data=package_data)
