"""SwitchFuse units files (SPEC 5): the shipped default, parsing and errors naming the line."""

from __future__ import annotations

import pytest

from vpr_analytics.analytics.units import (
    DEFAULT_UNITS_FILE,
    Unit,
    load_units,
    parse_units,
    resolve_units,
    union_techniques,
)
from vpr_analytics.errors import VprError


def test_default_units_are_the_thesis_table_5_2():
    units, source = load_units()
    assert source == str(DEFAULT_UNITS_FILE)
    assert [(u.name, u.techniques) for u in units] == [
        ("seasonal", ("alexnet_vpr", "amosnet", "hog")),
        ("illumination", ("hybridnet", "cohog", "calc")),
        ("day_night", ("netvlad", "regionvlad", "hybridnet")),
    ]
    # union in unit order, hybridnet kept at its first place
    assert union_techniques(units) == ["alexnet_vpr", "amosnet", "hog", "hybridnet", "cohog", "calc",
                                       "netvlad", "regionvlad"]


def test_units_keep_file_order_and_slug_ids(tmp_path):
    path = tmp_path / "u.toml"
    path.write_text('# mine\n[units]\nz_last = ["NetVLAD", "HOG"]\n"a-first" = ["CoHOG"]\n')
    units, _ = load_units(path)
    assert units == [Unit("z_last", ("netvlad", "hog"), 3), Unit("a-first", ("cohog",), 4)]


def test_dotted_form_is_accepted():
    assert parse_units('units.s = ["hog", "calc"]\n') == [Unit("s", ("hog", "calc"), 1)]


@pytest.mark.parametrize(("text", "line", "what"), [
    ('[units]\nseasonal = ["hog", "calc"\nother = ["x"]\n', 3, "malformed TOML"),
    ('[units]\nseasonal = ["hog" "calc"]\n', 2, "malformed TOML"),
    ('[units]\nok = ["hog"]\nseasonal = [\n  "hog",\n', 4, "end of file"),
    ('title = "mine"\n[units]\nseasonal = ["hog"]\n', 1, "unknown key 'title'"),
    ('[units]\nseasonal = ["hog"]\n\n[extra]\nx = 1\n', 4, "unknown key 'extra'"),
    ('[units]\nseasonal = ["hog"]\nempty = []\n', 3, "unit 'empty': is empty"),
    ('[units]\nseasonal = ["hog", 3]\n', 2, "must be strings, got 3"),
    ('[units]\nseasonal = "hog"\n', 2, "expected a list"),
    ('[units]\n\n[units.seasonal]\nx = 1\n', 3, "expected a list"),
    ('[units]\nunion = ["hog"]\n', 2, "unit name"),
    ('[units]\ns = ["hog", "HOG"]\n', 2, "more than once"),
    ('units = ["hog"]\n', 1, "expected a [units] table"),
    ('# nothing\n[units]\n', 2, "declares no unit"),
])
def test_bad_units_files_name_the_line(tmp_path, text, line, what):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(VprError) as info:
        load_units(path)
    message = str(info.value)
    assert message.startswith(f"{path}: line {line}"), message
    assert what in message


def test_missing_units_file(tmp_path):
    with pytest.raises(VprError, match="cannot read units file"):
        load_units(tmp_path / "nope.toml")


def test_resolve_skips_missing_techniques_with_a_note():
    units = [Unit("a", ("hog", "calc", "netvlad"), 2), Unit("b", ("cohog",), 3)]
    kept, notes = resolve_units(units, ["calc", "cohog", "hog"], "f.toml")
    assert kept == [Unit("a", ("hog", "calc"), 2), Unit("b", ("cohog",), 3)]
    assert notes == ["unit a: skipping technique(s) netvlad, not in the dataset"]


def test_unit_left_empty_is_an_error():
    with pytest.raises(VprError, match=r"^f.toml: line 3: unit 'b' has none of its techniques \(amosnet\)"):
        resolve_units([Unit("a", ("hog",), 2), Unit("b", ("amosnet",), 3)], ["hog"], "f.toml")
