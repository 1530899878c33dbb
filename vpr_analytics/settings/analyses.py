"""The settings of every analysis (docs/methods.md §1-7), each declared once.

Parts shared between analyses are classes of their own and are inherited, so a setting
has one declaration however many analyses use it: `FoldSettings` (k-fold
cross-validation: SwitchHit, SwitchFuse, MPF, voting's weighted and adaptive schemes,
the evidence table), `EvidenceSettings` (docs/methods.md §3), `SwitchHitSettings`
(§4, holds both), `SwitchFuseSettings` (§5: SwitchHit's settings, MPF's and the units),
`VoteSettings` (§6), `MetricsSettings` (§1), `OracleSettings` (§2), `CalibrationSettings`,
`ConfidenceSettings` and `SelectSettings` (§12), `SeqMatchSettings` (§13), `RecommendSettings` (§14).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import VprError
from .base import Settings, like, setting

FOLD_ORDERS = ("contiguous", "interleaved", "random")
LIKELIHOODS = ("bayes", "thesis")
CALIBRATIONS = ("minmax", "raw", "isotonic")
BIN_CALIBRATIONS = ("minmax", "raw")  # the docs/methods.md §3 calibrations of z before binning
EVIDENCES = ("top1", "margin", "ratio", "zscore")  # the confidence estimators of docs/methods.md §12
CONFIDENCE_CALIBRATIONS = ("isotonic", "bins")
SELECT_MODES = ("argmax", "cascade")
RANKINGS = ("query", "dataset")
REFERENCES = ("primary", "current")
ORDERS = ("complementarity", "sequential")
RECALL_BASES = ("all", "queries")
ORACLE_METHODS = ("auto", "exhaustive", "greedy")
MAX_EXHAUSTIVE = 5000  # the oracle's `auto` method: exhaustive up to this many subsets


@dataclass(frozen=True)
class FoldSettings(Settings):
    """k-fold cross-validation of the queries (docs/methods.md §4)."""

    folds: int = setting(4, "Cross-validation folds K.", low=2)
    fold_order: str = setting("contiguous", "How queries are split into folds.", choices=FOLD_ORDERS)
    seed: int = setting(0, "Seed of --fold-order random.")


@dataclass(frozen=True)
class EvidenceSettings(Settings):
    """The evidence of a technique's top-1 match (docs/methods.md §3)."""

    bins: int = setting(10, "Number of equal bins B of z.", low=1)
    likelihood: str = setting("bayes", "bayes: smoothed (W_b + alpha)/(W + alpha B); thesis: W_b / X_b.",
                              choices=LIKELIHOODS)
    alpha: float = setting(1.0, "Smoothing of the bayes likelihood.", low=0)
    calibration: str = setting("minmax", "minmax: training min-max, clipped, then binned; raw: score clipped to "
                                         "[0, 1], then binned; isotonic: the posterior is the isotonic calibrator "
                                         "fitted on the training folds (docs/methods.md §12), no bins.",
                               choices=CALIBRATIONS)
    evidence: str = setting("top1", "top1: top-1 score s1; margin: s1 - s2; ratio: 1 - (s2 - min) / (s1 - min); "
                                    "zscore: (s1 - mean) / sd over all refs (docs/methods.md §12).",
                            choices=EVIDENCES)


@dataclass(frozen=True)
class EvidenceTableSettings(EvidenceSettings, FoldSettings):
    """`vpr evidence`: the evidence, trained on the whole dataset unless --folds is given."""

    folds: int | None = like(FoldSettings, "folds", default=None,  # type: ignore[assignment]
                             help="Cross-validation folds K (default: train on the whole dataset).")


@dataclass(frozen=True)
class SwitchHitSettings(EvidenceSettings, FoldSettings):
    """Every docs/methods.md §3-4 setting of SwitchHit."""

    threshold: float = setting(0.5, "Accept a match if its posterior > theta.", low=0, high=1)
    ranking: str = setting("query", "How SwitchHit ranks the alternatives: query = by the query's P(C_AB), "
                                    "dataset = by the training folds' C_BA.", choices=RANKINGS)
    reference: str = setting("primary", "A in P(C_AB) (and C_BA): the primary, or the current technique.",
                             choices=REFERENCES)
    order: str = setting("complementarity", "complementarity: try by the ranking; sequential: try in list order "
                                            "(thesis Algorithm 1), ignoring --ranking.", choices=ORDERS)

    def evidence_config(self) -> EvidenceSettings:
        return self.part(EvidenceSettings)


@dataclass(frozen=True)
class CalibrationSettings(FoldSettings):
    """Cross-validated calibration of a confidence estimator into p(q) (docs/methods.md §12)."""

    calibration: str = setting("isotonic", "isotonic: isotonic regression on the training folds; bins: the "
                                           "docs/methods.md §3 posterior (--bins, --likelihood, --alpha, "
                                           "--bin-calibration).", choices=CONFIDENCE_CALIBRATIONS)
    bins: int = like(EvidenceSettings, "bins")
    likelihood: str = like(EvidenceSettings, "likelihood")
    alpha: float = like(EvidenceSettings, "alpha")
    bin_calibration: str = like(EvidenceSettings, "calibration", flag="--bin-calibration",
                                choices=BIN_CALIBRATIONS,
                                help="With --calibration bins: minmax (training min-max, clipped) or raw (clipped).")

    def evidence_settings(self, estimator: str) -> EvidenceSettings:
        """The evidence settings that calibrate `estimator` this way."""
        return EvidenceSettings(bins=self.bins, likelihood=self.likelihood, alpha=self.alpha, evidence=estimator,
                                calibration="isotonic" if self.calibration == "isotonic" else self.bin_calibration)


@dataclass(frozen=True)
class ConfidenceSettings(CalibrationSettings):
    """`vpr confidence`: how well each estimator predicts correct(q) (docs/methods.md §12)."""

    estimator: str = setting("all", "The estimator to assess, or all four.", choices=("all", *EVIDENCES))


@dataclass(frozen=True)
class SelectSettings(CalibrationSettings):
    """Calibrated selection over an ordered technique list (docs/methods.md §12)."""

    mode: str = setting("argmax", "argmax: run every technique, answer with the highest p; cascade: in order, "
                                  "accept the first with p > theta, else the highest p.", choices=SELECT_MODES)
    threshold: float = like(SwitchHitSettings, "threshold", help="Cascade: accept a technique if its p > theta.")
    estimator: str = setting("margin", "The confidence estimator; auto: per outer fold, the estimator whose "
                                       "selection is most accurate on the training folds (nested).",
                             choices=(*EVIDENCES, "auto"))


@dataclass(frozen=True)
class MpfSettings(FoldSettings):
    """MPF: the techniques with the best training-fold accuracy, fused (docs/methods.md §5)."""

    mpf_size: int = setting(3, "How many techniques MPF fuses.", low=1)


@dataclass(frozen=True)
class SwitchFuseSettings(SwitchHitSettings, MpfSettings):
    """SwitchFuse (docs/methods.md §5): SwitchHit's settings (its order is each unit's), MPF's, the units."""

    order: str = like(SwitchHitSettings, "order", flag="--unit-order",
                      help="How a unit picks: SwitchHit's ranking, or sequential (the thesis's Algorithm 1, "
                           "list order).")
    units: Path | None = setting(None, "TOML file of units (default: the thesis's units, shipped as "
                                       "vpr_analytics/fusion_units.toml).", kind=Path)

    def switchhit(self) -> SwitchHitSettings:
        return self.part(SwitchHitSettings)


@dataclass(frozen=True)
class VoteSettings(FoldSettings):
    """Ballot depth and the cross-validation behind the weighted and adaptive schemes (docs/methods.md §6)."""

    top_k: int = setting(10, "Ballot depth K: each voter ranks its top-K references.", low=1)
    folds: int = like(FoldSettings, "folds",
                      help="Cross-validation folds for weighted_* (voter weights) and adaptive (scheme choice).")


@dataclass(frozen=True)
class MetricsSettings(Settings):
    """The PR metrics' recall denominator (docs/methods.md §1)."""

    recall_base: str = setting("all", "PR recall denominator: all = correct queries (VPR-Bench), queries = "
                                      "queries with non-empty GT.", choices=RECALL_BASES)


@dataclass(frozen=True)
class OracleSettings(Settings):
    """The oracle subsets' listing (docs/methods.md §2)."""

    top: int = setting(5, "How many best subsets to list.", short="-n", low=1)
    method: str = setting("auto", f"auto: exhaustive when C(n, K) <= {MAX_EXHAUSTIVE}, else greedy.",
                          choices=ORACLE_METHODS)


NORMALISATIONS = ("minmax", "zscore", "none")
MAX_SEQUENCE_LENGTH = 1001  # a window longer than any traversal this toolkit has met


def parse_list(flag: str, text: str, kind: type, what: str) -> tuple:
    """The comma-separated values of `text` as `kind` (int or float), each given once; a VprError
    `--flag: ...` for an empty list, an empty item, a non-number or a repeated value."""
    if not isinstance(text, str):
        raise VprError(f"{flag}: expected {what} separated by commas, got {text!r}")
    items = [p.strip() for p in text.split(",")]
    if not text.strip() or any(not p for p in items):
        raise VprError(f"{flag}: expected {what} separated by commas, got {text!r}")
    values = []
    for item in items:
        try:
            value = kind(item)
        except ValueError:
            raise VprError(f"{flag}: {item!r} is not {'a whole number' if kind is int else 'a number'}") from None
        if kind is float and not math.isfinite(value):
            raise VprError(f"{flag}: {item!r} is not a finite number")
        if value in values:
            raise VprError(f"{flag}: {item} is given more than once")
        values.append(value)
    return tuple(values)


@dataclass(frozen=True)
class SeqMatchSettings(Settings):
    """Sequence matching (docs/methods.md §13): window lengths, velocities and the per-query normalisation."""

    length: str = setting("5", "Odd sequence length(s) L, comma-separated (e.g. 1,5,11,21): one technique "
                               "<T>_seq<L> per length.", metavar="L[,L...]")
    velocities: str = setting("1.0", "Velocities v > 0 (refs per query frame), comma-separated; the score is "
                                     "the best over them.", metavar="V[,V...]")
    normalise: str = setting("minmax", "Per-query normalisation before averaging: minmax, zscore or none.",
                             choices=NORMALISATIONS)

    def validate(self) -> None:
        super().validate()
        self.lengths()
        self.velocity_values()

    def lengths(self) -> tuple[int, ...]:
        """The window lengths asked for, in the order given (each odd, >= 1)."""
        values = parse_list("--length", self.length, int, "odd whole numbers")
        for n in values:
            if n < 1:
                raise VprError(f"--length: {n} is less than 1 (the window length in frames)")
            if n % 2 == 0:
                raise VprError(f"--length: {n} is even; a window centred on the query has an odd length")
            if n > MAX_SEQUENCE_LENGTH:
                raise VprError(f"--length: {n} is more than {MAX_SEQUENCE_LENGTH} frames")
        return values

    def velocity_values(self) -> tuple[float, ...]:
        """The velocities asked for, in the order given (each > 0)."""
        values = parse_list("--velocities", self.velocities, float, "numbers")
        for v in values:
            if v <= 0:
                raise VprError(f"--velocities: {v:g} is not > 0 (refs advanced per query frame)")
        return values


RECOMMEND_FAMILIES = ("single", "fusion", "voting", "selection", "switchhit", "switchfuse", "mpf")


@dataclass(frozen=True)
class RecommendSettings(FoldSettings):
    """`vpr recommend` (docs/methods.md §14): the outer folds (--folds, --fold-order, --seed; each
    trained candidate's inner cross-validation uses the same scheme inside the outer training
    queries), the budget and the candidate families. Every candidate runs with its own
    analysis's defaults (SwitchHit, MPF, voting, calibrated selection: docs/methods.md §4-6, §12)."""

    max_cost: float | None = setting(None, "Drop candidates that may run more than C techniques per query "
                                           "(default: no limit).", kind=float, low=1, metavar="C")
    families: str = setting("all", "Candidate families, comma-separated: all, or some of "
                                   f"{', '.join(RECOMMEND_FAMILIES)} (single is always included: the baseline).")
    units: Path | None = like(SwitchFuseSettings, "units")
