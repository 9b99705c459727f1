"""Write a dataset's scale table: each image's ground scale read off its labelled objects of
known size, and the median of the others where an image shows none whole:

    python -m riskland.training.estimate_scales ../shared/data/semantic_drone sdd --out datasets/semantic_drone_scales.csv
"""

from __future__ import annotations

import argparse
import csv

import numpy as np

from riskland.errors import RisklandError
from riskland.training.data import load_image_mask_folder
from riskland.training.scales import HEADER, estimate_scale


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m riskland.training.estimate_scales", description="Estimate each image's ground scale from objects of known size.")
    parser.add_argument("folder")
    parser.add_argument("encoding")
    parser.add_argument("--out", required=True, help="CSV to write: stem, metres_per_pixel, method")
    args = parser.parse_args(argv)
    pairs = load_image_mask_folder(args.folder, args.encoding, 1.0)
    estimates = {p.name.split("/", 1)[1]: estimate_scale(p.labels) for p in pairs}
    known = [e.metres_per_pixel for e in estimates.values() if e.metres_per_pixel is not None]
    if not known:
        raise RisklandError(f"{args.folder}: no image shows a whole object of known size")
    fallback = float(np.median(known))
    with open(args.out, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow((*HEADER, "method"))
        for stem, e in estimates.items():
            value, method = (e.metres_per_pixel, e.method) if e.metres_per_pixel is not None else (fallback, "the median of the others")
            writer.writerow((stem, f"{value:.4f}", method))
    print(f"wrote {args.out}: {len(estimates)} images, {len(known)} from objects, median {fallback:.4f} m/px")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
