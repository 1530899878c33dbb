"""SwitchHit on the real VPR-Bench matrices (Corridor, SPEDTEST; ../shared): the thesis's three
Corridor combinations run, state whether SwitchHit beat its best member, and agree with the
per-query reference. These are findings, not targets: nothing here asserts that SwitchHit wins.
"""

from __future__ import annotations

import re

import pytest
from click.testing import CliRunner
from reference import switchhit as ref

from vpr_analytics.analytics.switchhit import SwitchHitConfig, switchhit_decisions
from vpr_analytics.analytics.switchhit_report import member_outcomes, switchhit_comparison
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine

pytestmark = pytest.mark.slow

THESIS_COMBINATIONS = [["calc", "hog", "netvlad"], ["cohog", "hybridnet", "calc"], ["netvlad", "amosnet", "cohog"]]
VERDICT = re.compile(r"SwitchHit (beat|did not beat) its best member (\S+?):? .*\(Z = (-?[0-9.]+), p = ")


def reference_rows(engine: Engine, dataset: str, techniques: list[str]) -> dict[str, list[ref.Row]]:
    frame = engine.query("SELECT technique, query_id, top1_ref_id, CAST(top1_score AS DOUBLE) AS s, "
                         "CAST(top2_score AS DOUBLE) AS s2, correct FROM outcomes WHERE dataset = $d "
                         "ORDER BY technique, query_id", {"d": dataset})
    return {t: [ref.Row(r["query_id"], r["top1_ref_id"], r["s"], r["s2"], r["correct"])
                for r in frame.filter(frame["technique"] == t).iter_rows(named=True)] for t in techniques}


@pytest.mark.parametrize("dataset", ["corridor", "spedtest"])
@pytest.mark.parametrize("combo", THESIS_COMBINATIONS, ids=["+".join(c) for c in THESIS_COMBINATIONS])
def test_thesis_combinations(real_lake, dataset, combo):
    res = CliRunner().invoke(cli, ["--lake", str(real_lake.root), "switchhit", "-d", dataset, "-t", ",".join(combo),
                                   "--compare", "--no-save", "--format", "csv"])
    assert res.exit_code == 0, res.output
    match = VERDICT.search(res.stderr)
    assert match, res.stderr
    head, *lines = [r.split(",") for r in res.stdout.strip().splitlines()]
    col = {name: i for i, name in enumerate(head)}
    n_correct = {r[0]: int(r[1]) for r in lines}
    best = max(combo, key=lambda t: (n_correct[t], -combo.index(t)))
    gain = n_correct["switchhit"] - n_correct[best]
    assert match.group(2) == best and (match.group(1) == "beat") == (gain > 0)
    row = next(r for r in lines if r[0] == best)
    assert float(match.group(3)) == pytest.approx(float(row[col["z"]]), abs=0.005)
    assert int(row[col["n_first_only"]]) - int(row[col["n_second_only"]]) == gain
    # "significant" in the verdict exactly when p_holm over the members is below 0.05
    assert ("difference is significant" in res.stderr) == (float(row[col["p_holm"]]) < 0.05)


@pytest.mark.parametrize("variant", [{}, {"likelihood": "thesis"}, {"reference": "current"}, {"ranking": "dataset"},
                                     {"order": "sequential"}, {"evidence": "margin", "calibration": "raw"}])
def test_real_data_matches_reference(real_lake, variant):
    cfg = SwitchHitConfig(**variant)
    with Engine(real_lake.root) as eng:
        for combo in THESIS_COMBINATIONS:
            got = switchhit_decisions(eng, "corridor", combo, cfg)
            want = ref.switchhit(reference_rows(eng, "corridor", combo), combo, cfg)
            assert got["path"].to_list() == [w["path"] for w in want]
            assert got["chosen"].to_list() == [w["chosen"] for w in want]
            assert got["posterior"].to_list() == pytest.approx([w["posterior"] for w in want], abs=1e-12)


def test_spedtest_matches_reference_and_members(real_lake):
    combo = ["netvlad", "amosnet", "cohog"]
    with Engine(real_lake.root) as eng:
        got = switchhit_decisions(eng, "spedtest", combo, SwitchHitConfig())
        want = ref.switchhit(reference_rows(eng, "spedtest", combo), combo, SwitchHitConfig())
        members = member_outcomes(eng, "spedtest", combo)
        table, line = switchhit_comparison(eng, got, members, combo, with_metrics=False)
    assert got.height == 607 and got["chosen"].to_list() == [w["chosen"] for w in want]
    assert table.filter(table["system"] == "switchhit")["n_correct"][0] == sum(w["correct"] for w in want)
    assert "best member" in line
