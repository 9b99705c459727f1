"""The segmenter a configuration names. It lives above perception, because one of the two is
the emulator's label-reading oracle, and what flight loads (perception/) imports no emulator."""

from __future__ import annotations

from riskland.config import PerceptionConfig
from riskland.emulation.label_segmenter import LabelSegmenter
from riskland.perception import SHIPPED_MODEL
from riskland.perception.segmenter import NetworkSegmenter


Segmenter = NetworkSegmenter | LabelSegmenter


def open_segmenter(perception: PerceptionConfig) -> Segmenter:
    """The trained network (the shipped one unless `perception.model` says otherwise) or the
    label-reading oracle."""
    if perception.segmenter == "oracle":
        return LabelSegmenter(perception.risk_table or None)
    return NetworkSegmenter(
        perception.model or SHIPPED_MODEL, perception.risk_table or None, perception.threads,
        min_confidence=perception.min_confidence, unsure_level=perception.unsure_level,
    )
