"""What flight loads stays below the emulator, the training tools and the shell: perception, the
risk core and control import none of them (a fresh interpreter, so nothing else has loaded them).
test_import_rules.py reads the same rules, and the rest of them, from the source."""

from __future__ import annotations

import subprocess
import sys

FLIGHT = ("riskland.perception.segmenter", "riskland.perception.classes", "riskland.perception.tiling", "riskland.risk.pipeline", "riskland.control.lander")
ABOVE = ("riskland.emulation", "riskland.training", "riskland.evaluation", "riskland.daemon", "riskland.records", "riskland.vehicle", "riskland.camera", "riskland.bench", "riskland.cli")


def test_flight_modules_import_neither_the_emulator_nor_training_nor_the_shell() -> None:
    code = f"import sys; import {', '.join(FLIGHT)}; print(sorted(m for m in sys.modules if m.startswith({ABOVE!r})))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout
