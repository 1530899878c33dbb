"""Voting benchmarks: each scheme of SPEC 6 vs numpy, a per-query loop and pref_voting.

pref_voting (plurality, Borda, instant runoff) gets each query's ballots ready-made (truncated
linear orders, candidates = the union of the ballots) and is timed on a sample of queries
(it takes ~0.1 s per query); its time is scaled to all queries, so the ratio is per query.
Its tie-breaking and its Borda for truncated ballots (symmetric scores) differ from SPEC 6,
so instead of equality the share of queries whose winner set contains ours is reported.
"""

from __future__ import annotations

import numpy as np

from vpr_analytics.analytics.voting import (
    DEFAULT_TOP_K,
    VoteConfig,
    build_profile,
    scheme_winners,
    vote_decisions,
)
from vpr_analytics.engine import Engine

from . import lakeio, loops
from . import ref_numpy as rn
from .data import spedtest_lake
from .harness import Row, compare, pick, shape

SCHEMES = ("plurality", "borda", "condorcet", "contingent", "irv")


def _numpy_winners(b: rn.Ballots, scheme: str) -> np.ndarray:
    if scheme == "condorcet":
        return rn.condorcet(b)[0]
    return {"plurality": rn.plurality, "borda": rn.borda, "contingent": rn.contingent, "irv": rn.irv}[scheme](b)


def _pref_voting_methods() -> dict:
    from pref_voting.iterative_methods import instant_runoff_for_truncated_linear_orders
    from pref_voting.scoring_methods import borda_for_profile_with_ties, plurality

    return {"plurality": plurality, "borda": borda_for_profile_with_ties, "irv": instant_runoff_for_truncated_linear_orders}


def bench_voting() -> list[Row]:
    lake = spedtest_lake()
    if lake is None:
        return []
    ds, k = "spedtest", DEFAULT_TOP_K
    q, r = lakeio.shape(lake, ds)
    techs = lakeio.techniques(lake, ds)
    mats = lakeio.similarities(lake, ds, techs, q, r)
    ballots_mem = rn.Ballots([mats[t] for t in techs], k)
    n_loop = pick(150, 40)
    n_pref = pick(40, 5)
    pref = _pref_voting_methods()
    from pref_voting.profiles_with_ties import ProfileWithTies

    # pref_voting's input, built once (untimed): each query's ballots as rankings over their union
    profiles_input = [[{int(c): i for i, c in enumerate(ballots_mem.ballot[qi, v])} for v in range(len(techs))]
                      for qi in range(n_pref)]
    rows: list[Row] = []
    eng = Engine(lake.root)  # one session per case, as a user's (untimed: ~40 ms of views)
    for scheme in SCHEMES:

        def ours(scheme=scheme, eng=eng):
            return vote_decisions(eng, ds, techs, [scheme], VoteConfig(top_k=k))

        def numpy_full(scheme=scheme):
            m = lakeio.similarities(lake, ds, techs, q, r)
            return _numpy_winners(rn.Ballots([m[t] for t in techs], k), scheme)

        def numpy_in_memory(scheme=scheme):
            return _numpy_winners(rn.Ballots([mats[t] for t in techs], k), scheme)

        def loop(scheme=scheme):
            m = lakeio.similarities(lake, ds, techs, q, r)
            fn = loops.SCHEMES[scheme]
            return np.array([fn(loops.profile([m[t][i] for t in techs], k)) for i in range(n_loop)])

        def check(frame, got, scheme=scheme) -> None:
            mine = frame.sort("query_id")["winner_ref_id"].to_numpy()
            got = np.asarray(got)
            bad = np.flatnonzero(mine[:got.size] != got)
            if bad.size:
                raise AssertionError(f"{scheme}: {bad.size} of {got.size} winners differ, e.g. query {bad[0]}: "
                                     f"ours {mine[bad[0]]}, baseline {got[bad[0]]}")

        baselines = {"numpy": numpy_full, "numpy_in_memory": numpy_in_memory, "loop": loop}
        checks = {"numpy": check, "numpy_in_memory": check, "loop": check}
        per_query = {"loop": q / n_loop}
        extra = {"ballot_depth": k, "voters": len(techs), "loop_queries_timed": n_loop}
        rows += compare(f"vote {scheme}", shape(ds, q, r, len(techs), ballot=k), ours, baselines, check=checks,
                        per_query=per_query, extra=extra)
        if scheme not in pref:
            continue
        # per query, on the same ballots: our scheme SQL over the registered profile vs pref_voting
        method = pref[scheme]
        profile = build_profile(eng, ds, techs, k)
        agreement: dict[str, float] = {}

        def ours_ready(scheme=scheme, profile=profile):
            return scheme_winners(profile.pipeline, scheme, k)

        def pref_voting(method=method):
            return [method(ProfileWithTies(ranks, candidates=sorted({c for b in ranks for c in b})))
                    for ranks in profiles_input]

        def check_pref(frame, got, agreement=agreement) -> None:
            mine = frame.sort("query_id")["winner_ref_id"].to_list()
            agreement["share"] = float(np.mean([mine[i] in set(w) for i, w in enumerate(got)]))

        got = compare(f"vote {scheme} (ballots ready)", shape(ds, q, r, len(techs), ballot=k), ours_ready,
                      {"pref_voting": pref_voting}, check={"pref_voting": check_pref}, per_query={"pref_voting": q / n_pref},
                      extra={**extra, "pref_voting_queries_timed": n_pref,
                             "ours": "scheme SQL on the profile already built (as pref_voting gets its ballots)"})
        rows += got
        for row in got:
            row.extra["pref_voting_winners_contain_ours"] = agreement.get("share")
            row.extra["pref_voting_s_per_query"] = row.baseline_s / q
            row.extra["ours_s_per_query"] = row.ours_s / q
        profile.close()
    eng.close()
    return rows
