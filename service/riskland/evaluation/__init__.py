"""The paper's landing metrics, judged by a metric camera or a scene's labels, the SU/SC/DU/DC
trials and their report, and `riskland demo`. It may import the foundations, the core,
`emulation/` and `records/`. This module stays light: the command line reads its choices before
anything heavy is imported."""

import os

TRUTHS = ("auto", "metric-camera", "labels")
"""The references a landing is judged by: C_M's segmented view (Table 1), or the labels (Table 2);
`auto`, each scene by its labels where it has them, else by C_M. A metric camera that runs the
vehicle's own network cannot see that network's mistakes, so where a scene has labels they decide."""


def truth_for(truth: str, has_labels: bool) -> str:
    """The reference a scene is judged by under `truth`."""
    return ("labels" if has_labels else "metric-camera") if truth == "auto" else truth


def default_jobs() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
