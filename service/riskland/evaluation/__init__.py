"""The paper's landing metrics, judged by a metric camera or a scene's labels, the SU/SC/DU/DC
trials and their report, and `riskland demo`. It may import the foundations, the core,
`emulation/` and `records/`. This module stays light: the command line reads its choices before
anything heavy is imported."""

import os

TRUTHS = ("metric-camera", "labels")
"""The references a landing is judged by: C_M's segmented view (Table 1), or the labels (Table 2)."""


def default_jobs() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
