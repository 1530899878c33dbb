"""Where the project's data files live (sql/ and data_schema/ sit beside the package)."""

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
PROJECT_DIR = PACKAGE_DIR.parent
SQL_DIR = PROJECT_DIR / "sql"
SCHEMA_DIR = PROJECT_DIR / "data_schema"
