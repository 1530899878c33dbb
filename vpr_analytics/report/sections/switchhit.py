"""switchhit section (filled in as the analysis lands)."""

from __future__ import annotations

from ..items import Entry

SECTION = ("switchhit", "switchhit", "")
ENTRIES: list[Entry] = []
