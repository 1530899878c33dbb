"""voting section (filled in as the analysis lands)."""

from __future__ import annotations

from ..items import Entry

SECTION = ("voting", "voting", "")
ENTRIES: list[Entry] = []
