"""`riskland evaluate`: a model's scores on labelled real images, the Stanford campus maps place
by place, and unseen synthetic views, with each source said to be trained on or held out."""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import operator

from riskland.cli.perception import datasets
from riskland.errors import RisklandError
from riskland.perception import SHIPPED_MODEL


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from riskland.perception.classes import Cls
    from riskland.perception.segmenter import NetworkSegmenter
    from riskland.training.data import load_real_pairs
    from riskland.training.evaluate import evaluate, safe_classes, synthetic_validation

    if args.teacher:
        from riskland.training.teacher import TeacherSegmenter

        if args.min_confidence:
            raise RisklandError("evaluate: --min-confidence is for riskland models, not --teacher")
        segmenter = TeacherSegmenter(args.model, args.risk_table, threads=args.threads)
    else:
        segmenter = NetworkSegmenter(args.model, args.risk_table, args.threads, min_confidence=args.min_confidence, unsure_level=args.unsure_level)
    trained_on = set(segmenter.meta.trained_on.split(" + "))
    sets: dict[str, list] = {}
    for pair in (load_real_pairs(args.real_pairs) if args.real_pairs else []) + datasets("dataset", args.dataset):
        sets.setdefault(pair.source, []).append(pair)
    if args.synthetic:
        sets["synthetic"] = synthetic_validation(args.synthetic)
    if not sets and not args.stanford:
        raise RisklandError("evaluate: give --real-pairs DIR, --dataset FOLDER:ENCODING:MPP, --stanford DIR and/or --synthetic N")
    if not 0.01 <= args.gsd <= 1.0:
        raise RisklandError(f"--gsd: metres per network pixel within 0.01..1, got {args.gsd}")
    report: dict[str, object] = {}
    if sets:
        print(f"{'data':<32}{'high-risk IoU':>14}{'vehicle recall':>16}{'agent recall':>14}{'safe→high':>11}{'grass→high':>12}{'mIoU':>7}")
    for name, pairs in sets.items():
        scores = evaluate(segmenter, pairs, segmenter.lut, gsd_m=args.gsd)
        report[name] = dataclasses.asdict(scores)
        seen = "unseen scenes" if name == "synthetic" else "trained on" if name in trained_on else "held out"
        recall, agents, grass = ("-" if v is None else f"{v:.2f}" for v in (scores.vehicle_recall, scores.agent_recall, scores.grass_flagged_high))
        print(f"{name + ' (' + seen + ')':<32}{scores.high_risk_iou:>14.2f}{recall:>16}{agents:>14}{scores.safe_flagged_high:>11.2f}{grass:>12}{scores.miou:>7.2f}")
        if scores.safe_flagged_as:  # where the false alarms fall, and what they are taken for
            safe = [c.name.lower() for c, is_safe in zip(Cls, safe_classes(segmenter.lut)) if is_safe and c.name.lower() in scores.class_flagged_high]
            by_class = ", ".join(f"{c} {scores.class_flagged_high[c]:.2f}" for c in safe)
            called = ", ".join(f"{c} {100 * v:.0f}%" for c, v in sorted(scores.safe_flagged_as.items(), key=lambda kv: -kv[1]) if v >= 0.05)
            print(f"{'':<4}safe ground flagged high: {by_class}; taken for {called}")
    if args.stanford:
        report["stanford"] = _campus(segmenter, args.stanford, args.gsd)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
        print(f"wrote {args.json}")
    return 0


def _campus(segmenter, root: str, gsd_m: float) -> dict[str, dict]:  # noqa: ANN001
    """The campus table: each place of the Stanford maps, then all of them pooled."""
    from tqdm import tqdm

    from riskland.training.campus_maps import load_campus_maps, place_of, places_trained_on
    from riskland.training.evaluate import campus_scores, count, scores

    frames = load_campus_maps(root)
    trained = places_trained_on(segmenter.meta.trained_on)
    by_place: dict[str, list] = {}
    for frame in frames:
        by_place.setdefault(place_of(frame), []).append(frame)
    counts = {place: count(segmenter, group, gsd_m=gsd_m) for place, group in tqdm(by_place.items(), desc="campus maps", unit="place", leave=False)}
    counts["pooled"] = functools.reduce(operator.add, counts.values())  # each frame segmented once
    rows = {place: dataclasses.asdict(campus_scores(scores(c, segmenter.lut))) for place, c in counts.items()}
    print(f"\nStanford campus, Y-Net's maps, at {gsd_m:g} m per network pixel (targets: IoU ≥ 0.6, terrain safe ≥ 0.8, terrain→high ≤ 0.05, paving→high ≤ 0.10, hazard→safe ≤ 0.05)")
    columns = (  # the share each column reads, its title, its width
        ("terrain_read_safe", "terrain safe", 14),
        ("terrain_flagged_high", "terrain→high", 14),
        ("paving_flagged_high", "paving→high", 13),
        ("hazard_read_safe", "hazard→safe", 13),
        ("hazard_not_high", "hazard→not high", 17),
    )
    print(f"{'place':<32}{'high-risk IoU':>14}" + "".join(f"{title:>{width}}" for _, title, width in columns))
    for place, row in rows.items():
        seen = f"{len(by_place.get(place, frames))} frames" if place == "pooled" else "trained on" if place in trained else "held out"
        cells = ("-" if row[key] is None else f"{row[key]:.2f}" for key, _, _ in columns)
        print(f"{place + ' (' + seen + ')':<32}{row['high_risk_iou']:>14.2f}" + "".join(f"{c:>{w}}" for c, (_, _, w) in zip(cells, columns)))
    return rows


def add_evaluate(sub: argparse._SubParsersAction) -> None:
    evaluate = sub.add_parser("evaluate", help="score a model on labelled real pairs and unseen synthetic views")
    evaluate.add_argument("model", nargs="?", default=str(SHIPPED_MODEL), help="model file (default: models/riskland-unet.onnx)")
    evaluate.add_argument("--real-pairs", help="the real_pairs folder of ../shared/data (Potsdam, Vaihingen, LoveDA)")
    evaluate.add_argument("--dataset", action="append", default=[], metavar="FOLDER:ENCODING:MPP|SCALES.csv", help="also score a labelled dataset (as riskland train --dataset reads it); repeatable")
    evaluate.add_argument("--stanford", metavar="DIR", help="also score the Stanford campus place by place, by Y-Net's maps (../shared/data/stanford_drone)")
    evaluate.add_argument("--synthetic", type=int, default=40, help="synthetic views of unseen scenes to score (default 40; 0 for none)")
    evaluate.add_argument("--gsd", type=float, default=0.08, metavar="M", help="metres per network pixel the images are read at (default 0.08, about 15 m up; 0.2 is about 37 m)")
    evaluate.add_argument("--risk-table", help="class→risk TOML (default: the built-in table)")
    evaluate.add_argument("--min-confidence", type=float, default=0.0, metavar="P", help="confidence-aware risk: raise the risk where the top class probability is below P (default 0: off)")
    evaluate.add_argument("--unsure-level", type=int, default=3, metavar="L", help="the risk level given at least to unsure pixels (default 3)")
    evaluate.add_argument("--teacher", action="store_true", help="MODEL is an ESPNetv2 Cityscapes state_dict (../shared/pretrained/espnetv2), scored through its Cityscapes→riskland mapping")
    evaluate.add_argument("--json", metavar="OUT.json", help="also write every score here")
    evaluate.add_argument("--threads", type=int, default=2)
    evaluate.set_defaults(func=_cmd_evaluate)
