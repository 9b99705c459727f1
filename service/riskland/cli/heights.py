"""`riskland heights`: the height above the ground of every pixel of a frame, from its parallax
against an earlier frame of the same camera with both poses known (perception/parallax.py), and
`riskland heights-eval`: those heights scored against the Brighton Beach survey's references
(evaluation/brighton.py)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from riskland.errors import RisklandError

if TYPE_CHECKING:  # the command line imports what a command needs only when it runs
    import numpy as np

    from riskland.camera.pose_table import PoseTable
    from riskland.perception.parallax import ParallaxParams, PinholeView

# Measured on the 15 consecutive in-strip pairs of Brighton Beach (evaluation/brighton.py): 640 px
# keeps a pair near 0.1 s; wider loses canopy to the flow's smaller search range, narrower reads
# more flat ground as raised. The planes cover crowns up to 15 m, the tallest there.
WORK_WIDTH_PX = 640
SWEEP_HEIGHTS_M = (0.0, 5.0, 10.0, 15.0)
# Pixels that a point this high would take out of the earlier frame are unknown: there a crown
# finds a consistent wrong match near the ground. 8 m takes Brighton's crowns read flat from 7.8%
# to 4.9%, and its flat ground estimated from 60% to 51%.
VISIBLE_HEIGHT_M = 8.0
ELEVATED_M = 1.0
UNKNOWN_CM = 65535
# A principal point this far (a share of the size) from the image's centre (real lenses: a few per
# cent) means the intrinsics are for another size of the frame: at twice the size it is a quarter off.
MAX_CENTRE_OFF = 0.15


def _params(work_width: int, sweep: tuple[float, ...]) -> ParallaxParams:
    from riskland.perception.parallax import ParallaxParams

    if work_width < 16:
        raise RisklandError(f"--work-width: must be at least 16 px, got {work_width}")
    return ParallaxParams(work_width_px=work_width, sweep_heights_m=sweep, visible_height_m=VISIBLE_HEIGHT_M)


def _sweep(text: str) -> tuple[float, ...]:
    try:
        levels = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected heights in metres separated by commas, got {text!r}") from None
    if not levels:
        raise argparse.ArgumentTypeError("give at least one height")
    return levels


def _frame_and_view(path: str, table: PoseTable) -> tuple[np.ndarray, PinholeView]:
    import cv2

    from riskland.perception.parallax import PinholeView

    record = table.record(path)  # first, so that a frame the table lacks is named before it is read
    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        raise RisklandError(f"{path}: cannot read image")
    h, w = image.shape[:2]
    if abs(record.cx_px - (w - 1) / 2) > MAX_CENTRE_OFF * w or abs(record.cy_px - (h - 1) / 2) > MAX_CENTRE_OFF * h:
        raise RisklandError(
            f"{path}: is {w}x{h} px but {table.path} line {record.row} puts its principal point at "
            f"({record.cx_px:g}, {record.cy_px:g}): the intrinsics are for another size of the frame"
        )
    return image, PinholeView(record.K, record.R_world_from_camera, record.centre_m)


def heights_png(height_m: np.ndarray) -> np.ndarray:
    """Centimetres above the ground, 0..65534 (below the ground reads 0), 65535 where unknown."""
    import numpy as np  # noqa: F811 (at run time, not only for the type checker)

    known = np.isfinite(height_m)
    cm = np.clip(np.round(np.where(known, height_m, 0.0) * 100.0), 0, UNKNOWN_CM - 1)
    return np.where(known, cm, UNKNOWN_CM).astype(np.uint16)


def _cmd_heights(args: argparse.Namespace) -> int:
    import time

    import cv2

    from riskland.camera.pose_table import read_pose_table
    from riskland.perception.parallax import ParallaxEstimator

    params = _params(args.work_width, args.sweep)
    table = read_pose_table(args.poses)
    image_now, view_now = _frame_and_view(args.frame, table)
    image_then, view_then = _frame_and_view(args.earlier, table)
    start = time.perf_counter()
    estimate = ParallaxEstimator(params).estimate(image_now, view_now, image_then, view_then)
    seconds = time.perf_counter() - start
    if not cv2.imwrite(args.out, heights_png(estimate.height_m)):
        raise RisklandError(f"{args.out}: cannot write image")
    known = estimate.known
    elevated = estimate.elevated(ELEVATED_M)
    print(f"baseline        {estimate.baseline_m:.2f} m")
    print(f"estimated       {100 * estimate.known_share:.1f}% of the pixels")
    print(f"elevated        {100 * elevated.sum() / max(1, known.sum()):.1f}% of the estimated pixels are {ELEVATED_M:g} m or more above the ground")
    print(f"ground offset   {estimate.ground_offset_m:+.2f} m (the fitted ground over the poses' z = 0)")
    print(f"wall time       {seconds:.2f} s")
    written = [args.out]
    if args.picture:
        from riskland.evaluation.brighton import write_heights_picture

        write_heights_picture(args.picture, image_now, estimate.height_m, title=f"{Path(args.frame).name} from {Path(args.earlier).name}")
        written.append(args.picture)
    print("wrote " + ", ".join(written))
    return 0


def add_heights(sub: argparse._SubParsersAction) -> None:
    heights = sub.add_parser("heights", help="height above the ground of every pixel, from the parallax against an earlier frame")
    heights.add_argument("frame", metavar="FRAME", help="the frame to measure (any OpenCV-readable image)")
    heights.add_argument("--from", dest="earlier", required=True, metavar="EARLIER", help="an earlier frame of the same camera, a few metres away")
    heights.add_argument("--poses", required=True, metavar="POSES.csv", help="both frames' poses and intrinsics (image,east_m,north_m,up_m,qw,qx,qy,qz,focal_px,cx_px,cy_px)")
    heights.add_argument("--out", required=True, metavar="HEIGHTS.png", help="write the heights: uint16 centimetres at FRAME's size, 65535 where unknown")
    heights.add_argument("--picture", metavar="PICTURE.png", help="also write the frame beside its heights in colour")
    heights.add_argument("--work-width", type=int, default=WORK_WIDTH_PX, metavar="PX", help=f"width the frames are measured at (default {WORK_WIDTH_PX})")
    heights.add_argument("--sweep", type=_sweep, default=SWEEP_HEIGHTS_M, metavar="M,M,...", help="heights of the planes the earlier frame is warped through (default 0,5,10,15)")
    heights.set_defaults(func=_cmd_heights)


def _cmd_heights_eval(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from riskland.camera.pose_table import read_pose_table
    from riskland.evaluation import brighton
    from riskland.perception.parallax import PinholeView

    data = Path(args.data)
    table = read_pose_table(data / "poses" / "riskland_poses.csv")
    views = {r.image: PinholeView(r.K, r.R_world_from_camera, r.centre_m) for r in table.records}
    pairs = brighton.consecutive_pairs()
    if args.both_directions:
        pairs += [(then, now) for now, then in pairs]
    columns = ("flat_known_pct", "flat_elevated_pct", "canopy_known_pct", "canopy_low_pct", "canopy_high_pct")
    print(f"{'now':<13}{'then':<13}{'base m':>7}{'known%':>7}  {'flat est%':>9}{'flat≥1m%':>9}{'can est%':>9}{'can<1m%':>8}{'can≥2m%':>8}{'s':>6}")
    with tqdm(total=len(pairs), desc="pairs", unit="pair", leave=False) as bar:

        def line(score: brighton.PairScore) -> None:
            s = brighton.shares(score)
            bar.write(f"{score.now:<13}{score.then:<13}{score.baseline_m:>7.2f}{100 * score.known_share:>7.1f}  " + "".join(f"{s[c]:>{9 if i < 3 else 8}.1f}" for i, c in enumerate(columns)) + f"{score.seconds:>6.2f}")
            bar.update()

        result = brighton.run_brighton(data, _params(args.work_width, args.sweep), views, pairs, on_pair=line)
    pooled = result["pooled"]
    print(f"{'pooled':<26}{'':>14}" + "".join(f"{pooled[c]:>{9 if i < 3 else 8}.1f}" for i, c in enumerate(columns)) + f"{pooled['seconds_per_pair']:>6.2f}")
    for key, (sense, target) in brighton.TARGETS.items():
        met = pooled[key] >= target if sense == ">=" else pooled[key] <= target
        print(f"  {key:<18} {pooled[key]:5.1f}  target {sense} {target:g}  {'met' if met else 'NOT met'}")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "heights-eval.json").write_text(json.dumps(result, indent=1))
        brighton.write_pair_picture(out / "real-pair-heights.png", data, views, *brighton.PICTURE_PAIR, _params(args.work_width, args.sweep))
        print(f"wrote {out / 'heights-eval.json'}, {out / 'real-pair-heights.png'}")
    return 0


def add_heights_eval(sub: argparse._SubParsersAction) -> None:
    evaluate = sub.add_parser("heights-eval", help="score the parallax heights against the Brighton Beach survey's flat ground and tree crowns")
    evaluate.add_argument("--data", default="../shared/data/brighton_beach", metavar="DIR", help="the Brighton Beach folder (default ../shared/data/brighton_beach)")
    evaluate.add_argument("--out", metavar="DIR", help="write heights-eval.json and real-pair-heights.png (DJI_0026 from DJI_0025: lawn, road and crowns) here")
    evaluate.add_argument("--both-directions", action="store_true", help="also score each pair the other way round (now the earlier frame)")
    evaluate.add_argument("--work-width", type=int, default=WORK_WIDTH_PX, metavar="PX", help=f"width the frames are measured at (default {WORK_WIDTH_PX})")
    evaluate.add_argument("--sweep", type=_sweep, default=SWEEP_HEIGHTS_M, metavar="M,M,...", help="heights of the planes the earlier frame is warped through (default 0,5,10,15)")
    evaluate.set_defaults(func=_cmd_heights_eval)
