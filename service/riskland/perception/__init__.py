"""Perception, as flight loads it: the class set, class→risk tables, the networks and the
segmenter that runs them, and tiling. It may import the foundations and `risk/`; never the
emulator or training, so that flight stays small (tests/test_layers.py checks what it loads)."""

import sys
from pathlib import Path

_MODEL_NAME = "riskland-unet.onnx"
# The weights the project trained and ships (see models/MODEL_CARD.md): in the source tree, or
# where a wheel installs them.
_MODEL_DIRS = (Path(__file__).resolve().parents[3] / "models", Path(sys.prefix) / "share" / "riskland" / "models")
SHIPPED_MODEL = next((d / _MODEL_NAME for d in _MODEL_DIRS if (d / _MODEL_NAME).is_file()), _MODEL_DIRS[0] / _MODEL_NAME)
