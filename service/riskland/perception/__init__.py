"""Perception: class set, class→risk tables and segmenters."""

from pathlib import Path

# The weights the project trained and ships (see models/MODEL_CARD.md), in the source tree.
SHIPPED_MODEL = Path(__file__).resolve().parents[3] / "models" / "riskland-unet.onnx"
