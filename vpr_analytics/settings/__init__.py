"""Every setting of the toolkit, declared once (see base.py): analyses.py and ingest.py.

`ALL` lists the settings classes; the CLI's options are generated from them
(vpr_analytics/cli/options.py), and tests/test_settings.py checks that no default is
declared anywhere else.
"""

from __future__ import annotations

from .analyses import (
    CalibrationSettings,
    ConfidenceSettings,
    EvidenceSettings,
    EvidenceTableSettings,
    FoldSettings,
    MetricsSettings,
    MpfSettings,
    OracleSettings,
    RecommendSettings,
    SelectSettings,
    SeqMatchSettings,
    SwitchFuseSettings,
    SwitchHitSettings,
    VoteSettings,
)
from .base import Settings, Spec
from .ingest import GtRequest, ScoresSettings, StorageSettings, TutorialSettings, VmeSettings

ALL: tuple[type[Settings], ...] = (
    FoldSettings, EvidenceSettings, EvidenceTableSettings, SwitchHitSettings, MpfSettings, SwitchFuseSettings,
    VoteSettings, MetricsSettings, OracleSettings, RecommendSettings, GtRequest, ScoresSettings, StorageSettings,
    TutorialSettings, VmeSettings, CalibrationSettings, ConfidenceSettings, SelectSettings, SeqMatchSettings,
)

__all__ = [
    "ALL", "CalibrationSettings", "ConfidenceSettings", "EvidenceSettings", "EvidenceTableSettings", "FoldSettings",
    "GtRequest", "MetricsSettings", "MpfSettings", "OracleSettings", "RecommendSettings", "ScoresSettings",
    "SelectSettings", "SeqMatchSettings", "Settings", "Spec", "StorageSettings", "SwitchFuseSettings",
    "SwitchHitSettings", "TutorialSettings", "VmeSettings", "VoteSettings",
]
