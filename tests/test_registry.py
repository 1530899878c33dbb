"""The dataset registry: package entries, users' own files, errors naming the file and key."""

from __future__ import annotations

from pathlib import Path

import pytest

from vpr_analytics.datasets.registry import ENV_VAR, digits_key, get_entry, load_registry
from vpr_analytics.errors import VprError

THESIS_VPRBENCH = {"corridor", "spedtest", "17places", "essex3in1", "crossseason", "synthia", "living", "tokyo247",
                   "nordland_vprbench"}


def test_package_entries():
    reg = load_registry()
    assert THESIS_VPRBENCH | {"gardens", "nordland"} <= set(reg)
    g = reg["gardens"]
    assert (g.refs, g.queries, g.gt_rule, g.gt_n) == ("day_right", "night_right", "tolerance", 2)
    assert any("4590133" in s.url for s in g.sources)
    n = reg["nordland"]
    assert (n.refs, n.queries, n.gt_rule, n.gt_n, n.globs) == ("summer", "winter", "tolerance", 2, ("images-*.png",))
    assert n.params["sad"] == {"width": 64, "height": 32}
    for name in THESIS_VPRBENCH:
        e = reg[name]
        assert (e.queries, e.refs, e.gt_rule, e.gt_file) == ("query", "ref", "vprbench_npy", "ground_truth_new.npy")
        assert e.citation and e.thesis
    assert reg["spedtest"].folders[0] == "SPEDTEST"  # `extends` keeps the layout, replaces the folders


def test_digits_sort_order():
    names = ["images-00100.png", "images-00010.png", "images-00020.png", "Image2.jpg", "Image10.jpg"]
    assert [p.name for p in sorted(map(Path, names), key=digits_key)] == [
        "Image2.jpg", "Image10.jpg", "images-00010.png", "images-00020.png", "images-00100.png"]


def test_user_file_adds_and_overrides(tmp_path, monkeypatch):
    mine = tmp_path / "mine.toml"
    mine.write_text("""
[datasets.office]
title = "My office"
queries = "evening"
refs = "morning"
glob = "*.png"
gt = { rule = "tolerance", n = 1 }

[datasets.gardens]
extends = "gardens"
gt = { rule = "tolerance", n = 5 }
""")
    reg = load_registry([mine])
    assert reg["office"].folders == ("office",) and reg["office"].origin == str(mine)
    assert reg["gardens"].gt_n == 5 and reg["gardens"].refs == "day_right"
    monkeypatch.setenv(ENV_VAR, str(mine))
    assert get_entry("office").title == "My office"


@pytest.mark.parametrize(("text", "message"), [
    ('[datasets.x]\ntitle = "x"\nqueries = "q"\nrefs = "r"\ngt = { rule = "magic" }\n', r"datasets\.x\.gt\.rule: must be one of"),
    ('[datasets.x]\ntitle = "x"\nqueries = "q"\ngt = { rule = "tolerance", n = 1 }\n', r"datasets\.x\.refs: is required"),
    ('[datasets.x]\ntitle = "x"\nqueries = "q"\nrefs = "../r"\ngt = { rule = "tolerance", n = 1 }\n', r"datasets\.x\.refs: must be a folder"),
    ('[datasets.x]\ntitle = "x"\nqueries = "q"\nrefs = "r"\ngt = { rule = "tolerance", n = -1 }\n', r"datasets\.x\.gt\.n: must be an integer"),
    ('[datasets.x]\ntitle = "x"\nqueries = "q"\nrefs = "r"\ncolour = 1\ngt = { rule = "tolerance", n = 1 }\n', r"datasets\.x: unknown key"),
    ('[datasets.x]\nextends = "nothing"\n', r"datasets\.x\.extends: no dataset 'nothing'"),
    ('[datasets.x]\ntitle = "x"\nqueries = "q"\nrefs = "r"\ngt = { rule = "tolerance", n = 1 }\n'
     '[[datasets.x.sources]]\nurl = "http://a/b.zip"\nsha256 = "abc"\n', r"datasets\.x\.sources\[0\]\.sha256: must be 64 hex"),
    ('[datasets.X]\ntitle = "x"\n', r"datasets\.X: dataset names must be lowercase"),
    ("[datasets.x\n", "not valid TOML"),
])
def test_bad_user_file_names_file_and_key(tmp_path, text, message):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(VprError, match=message) as info:
        load_registry([bad])
    assert str(bad) in str(info.value)


def test_missing_user_file_and_unknown_dataset(tmp_path):
    with pytest.raises(VprError, match="registry file not found"):
        load_registry([tmp_path / "nope.toml"])
    with pytest.raises(VprError, match="unknown dataset 'atlantis'.*--registry FILE"):
        get_entry("atlantis")


def test_missing_folder_message_lists_candidates_and_fetch(tmp_path):
    entry = get_entry("gardens")
    with pytest.raises(VprError) as info:
        entry.locate(tmp_path)
    text = str(info.value)
    for cand in entry.candidates(tmp_path):
        assert str(cand) in text
    assert "vpr fetch gardens" in text and "GardensPoint_Walking.zip" in text
    with pytest.raises(VprError, match="Download it from https://bit.ly/2QVBOym"):
        get_entry("nordland").locate(tmp_path)


def test_sources_declare_their_unpacked_size(tmp_path):
    path = tmp_path / "r.toml"
    path.write_text('[datasets.x]\ntitle = "x"\nqueries = "q"\nrefs = "r"\ngt = { rule = "tolerance", n = 0 }\n'
                    'sources = [{ url = "https://example.org/x.zip", unpacked_bytes = 123456 }]\n')
    assert get_entry("x", [path]).sources[0].unpacked_bytes == 123456
    path.write_text(path.read_text().replace("123456", "-1"))
    with pytest.raises(VprError, match=r"datasets\.x\.sources\[0\]\.unpacked_bytes: must be a whole number of bytes"):
        load_registry([path])


@pytest.mark.parametrize("folder", ["../up", "/abs", "a/../../b", ".", "C:\\\\x"])
def test_folders_stay_inside_the_data_dir(tmp_path, folder):
    path = tmp_path / "r.toml"
    path.write_text(f'[datasets.x]\ntitle = "x"\nfolders = ["ok", "{folder}"]\nqueries = "q"\nrefs = "r"\n'
                    'gt = { rule = "tolerance", n = 0 }\n')
    with pytest.raises(VprError, match=rf"{path}: datasets\.x\.folders: .* is not a relative path inside"):
        load_registry([path])
