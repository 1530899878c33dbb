"""Every error the CLI prints is one line, whatever the file names it quotes hold."""

from __future__ import annotations

import pytest

from vpr_analytics.cli.main import main
from vpr_analytics.errors import one_line


def test_control_characters_are_escaped_and_the_rest_kept():
    assert one_line("a\nb\rc\td") == "a\\nb\\rc\\td"
    assert one_line("café ∞ plain text") == "café ∞ plain text"
    assert one_line("\x00\x1b") == "\\x00\\x1b"


def test_a_folder_name_with_a_newline_stays_on_one_line(tmp_path, capsys):
    tree = tmp_path / "a\nb"
    (tree / "precomputed_matches" / "ds").mkdir(parents=True)
    (tree / "datasets" / "ds").mkdir(parents=True)
    with pytest.raises(SystemExit) as stop:
        main(["--lake", str(tmp_path / "lake"), "ingest", "vprbench", str(tree), "-d", "ds"])
    assert stop.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("Error: ") and "a\\nb" in err, err
    assert not (tmp_path / "lake").exists() or not any((tmp_path / "lake").rglob("*.parquet"))
