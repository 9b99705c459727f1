"""Commands for the network: `segment`, `export`, `train`, `pretrain` and `pseudo-label` (`evaluate` has
its own module)."""

from __future__ import annotations

import argparse

from riskland.errors import RisklandError
from riskland.perception import SHIPPED_MODEL
from riskland.perception.tiling import TRAINED_GSD_M


def datasets(flag: str, specs: list[str]) -> list:
    """The labelled images of every `FOLDER:ENCODING:SCALE` given to `--flag`, SCALE being metres
    per pixel for every image or a scale table (.csv) that gives each its own."""
    from pathlib import Path

    from riskland.training.data import load_image_mask_folder

    pairs = []
    for spec in specs:
        try:
            folder, encoding, mpp = spec.rsplit(":", 2)
            scale: float | Path = Path(mpp) if mpp.lower().endswith(".csv") else float(mpp)
        except ValueError:
            raise RisklandError(f"--{flag}: expected FOLDER:ENCODING:METRES_PER_PIXEL or FOLDER:ENCODING:SCALES.csv, got {spec!r}") from None
        pairs += load_image_mask_folder(folder, encoding, scale)
    return pairs


def _unlabelled(specs: list[str]) -> list:
    """The images of every `FOLDER:METRES_PER_PIXEL` given to --images."""
    from riskland.training.data import load_unlabelled

    images = []
    for spec in specs:
        folder, _, mpp = spec.rpartition(":")
        try:
            scale = float(mpp)
        except ValueError:
            raise RisklandError(f"--images: expected FOLDER:METRES_PER_PIXEL, got {spec!r}") from None
        images += load_unlabelled(folder, scale)
    return images


def _cmd_segment(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from riskland.records.overlay import tint_risk
    from riskland.perception.classes import Cls

    if args.list_classes:
        for c in Cls:
            print(f"{int(c):>3}  {c.name.lower()}")
        return 0
    if not args.image:
        raise RisklandError("segment: give an IMAGE (or --list-classes)")
    from riskland.perception.segmenter import NetworkSegmenter
    from riskland.perception.tiling import segment_at_scale

    image = cv2.imread(args.image, cv2.IMREAD_COLOR)
    if image is None:
        raise RisklandError(f"{args.image}: cannot read image")
    if args.metres_per_pixel is not None and not args.metres_per_pixel > 0:
        raise RisklandError(f"--metres-per-pixel: must be > 0, got {args.metres_per_pixel}")
    segmenter = NetworkSegmenter(args.model, threads=args.threads)
    ids = segment_at_scale(segmenter, image, args.metres_per_pixel) if args.metres_per_pixel else segmenter.classes(image)
    risk = cv2.LUT(ids, segmenter.lut)
    written = []
    for path, data in ((args.out, ids), (args.risk, risk), (args.overlay, tint_risk(image, risk, 0.45) if args.overlay else None)):
        if path:
            if not cv2.imwrite(path, data):
                raise RisklandError(f"{path}: cannot write image")
            written.append(path)
    counts = np.bincount(ids.ravel(), minlength=len(Cls)) / ids.size
    print("  ".join(f"{Cls(i).name.lower()} {100 * f:.0f}%" for i, f in enumerate(counts) if f >= 0.005))
    if written:
        print("wrote " + ", ".join(written))
    return 0


def add_segment(sub: argparse._SubParsersAction) -> None:
    segment = sub.add_parser("segment", help="segment an aerial image into classes and risk")
    segment.add_argument("image", nargs="?", help="the image (BGR as any OpenCV-readable file)")
    segment.add_argument("--model", default=str(SHIPPED_MODEL), help="model file (default: models/riskland-unet.onnx)")
    segment.add_argument("--metres-per-pixel", type=float, help="the image's ground scale: segment it in tiles at the model's scale")
    segment.add_argument("--out", metavar="MASK.png", help="write the class ids (see --list-classes)")
    segment.add_argument("--risk", metavar="RISK.png", help="write the risk levels 0..4")
    segment.add_argument("--overlay", metavar="OVERLAY.png", help="write the image with the risk tinted over it")
    segment.add_argument("--list-classes", action="store_true", help="list the class ids and stop")
    segment.add_argument("--threads", type=int, default=2)
    segment.set_defaults(func=_cmd_segment)


def _cmd_export(args: argparse.Namespace) -> int:
    from riskland.perception.torch_model import export_onnx, export_torchscript, load_model

    if not (args.torchscript or args.onnx):
        raise RisklandError("export: give --torchscript OUT.ts, --onnx OUT.onnx, or both")
    model, meta = load_model(args.model)
    for out, export in ((args.torchscript, export_torchscript), (args.onnx, export_onnx)):
        if out:
            export(model, meta, out, confidence=args.with_confidence)
            print(f"wrote {out}")
    return 0


def add_export(sub: argparse._SubParsersAction) -> None:
    export = sub.add_parser("export", help="export a model to TorchScript and/or ONNX")
    export.add_argument("model", help="a model file written by riskland train")
    export.add_argument("--torchscript", metavar="OUT.ts", help="write the traced, frozen TorchScript classifier here")
    export.add_argument("--onnx", metavar="OUT.onnx", help="write the ONNX classifier here (run by onnxruntime, the fastest)")
    export.add_argument("--with-confidence", action="store_true", help="also output the winning class's probability, for perception.min_confidence (costs about 2 ms a frame)")
    export.set_defaults(func=_cmd_export)


def _campus_places(args: argparse.Namespace) -> tuple[str, ...]:
    """The Stanford places to train on: all but --hold-out-place, or none without --stanford."""
    from riskland.training.campus_maps import PLACES

    if args.hold_out_place and not args.stanford:
        raise RisklandError("--hold-out-place: give --stanford DIR too")
    unknown = sorted(set(args.hold_out_place) - set(PLACES))
    if unknown:
        raise RisklandError(f"--hold-out-place: unknown place {unknown[0]!r} (known: {', '.join(PLACES)})")
    return tuple(p for p in PLACES if p not in args.hold_out_place) if args.stanford else ()


def _cmd_train(args: argparse.Namespace) -> int:
    from riskland.training.data import load_real_pairs
    from riskland.training.train import TrainConfig, train

    real = load_real_pairs(args.real_pairs, exclude=tuple(args.hold_out)) if args.real_pairs else []
    real += datasets("dataset", args.dataset)
    extra = datasets("extra", args.extra)
    if args.init and args.finetune:
        raise RisklandError("--finetune: starts from a whole trained model; --init from pretrained weights: give one")
    campus = _campus_places(args)
    shares: tuple[tuple[str, float], ...] = ()
    if campus:
        from riskland.training.campus_maps import SOURCE, Teaching, load_campus_maps

        real += load_campus_maps(args.stanford, campus, teaching=Teaching(args.campus_structure, args.campus_terrain, args.campus_tree))
        shares = ((SOURCE, args.campus_share),) if args.campus_share is not None else ()
    elif args.campus_share is not None:
        raise RisklandError("--campus-share: give --stanford DIR too")
    for flag in ("real_share", "paste_share", "woods", "street_trees", "extra_share", "campus_share"):
        if getattr(args, flag) is not None and not 0.0 <= getattr(args, flag) <= 1.0:
            raise RisklandError(f"--{flag.replace('_', '-')}: must be within 0..1, got {getattr(args, flag)}")
    if args.input_hw and any(v <= 0 or v % 32 for v in args.input_hw):
        raise RisklandError(f"--input-hw: both sides must be positive multiples of 32, got {args.input_hw[0]} {args.input_hw[1]}")
    config = TrainConfig(
        steps=args.steps, batch=args.batch, lr=args.lr, seed=args.seed, threads=args.threads, real_share=args.real_share,
        paste_share=args.paste_share, woods=args.woods, street_trees=args.street_trees, init=args.init or "", finetune=args.finetune or "",
        extra_share=args.extra_share if extra else 0.0, encoder=args.encoder, balance=args.balance, source_shares=shares,
        **({"widths": tuple(args.widths)} if args.widths else {}),
        **({"input_hw": tuple(args.input_hw)} if args.input_hw else {}),
    )
    names = sorted({p.source for p in real + extra})
    if campus:  # which places, so that evaluate can say which it holds out
        from riskland.training.campus_maps import SOURCE, trained_on_entry

        names = [trained_on_entry(campus) if n == SOURCE else n for n in names]
    trained_on = " + ".join((["synthetic"] if not args.no_synthetic else []) + names)
    losses = train(config, args.out, real, synthetic=not args.no_synthetic, resume=args.resume, trained_on=trained_on, extra=extra)
    print(f"loss {sum(losses[:20]) / min(20, len(losses)):.3f} -> {sum(losses[-20:]) / min(20, len(losses)):.3f}; wrote {args.out}/model.pt")
    return 0


def add_train(sub: argparse._SubParsersAction) -> None:
    train = sub.add_parser("train", help="train the segmentation network")
    train.add_argument("--out", required=True, help="folder for checkpoint.pt and model.pt")
    train.add_argument("--steps", type=int, default=3000)
    train.add_argument("--batch", type=int, default=12)
    train.add_argument("--lr", type=float, default=3e-3)
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--threads", type=int, default=2)
    train.add_argument("--real-pairs", help="the real_pairs folder of ../shared/data (Potsdam, Vaihingen, LoveDA)")
    train.add_argument("--hold-out", action="append", default=[], metavar="NAME", help="leave a real pair out (e.g. vaihingen); repeatable")
    train.add_argument("--dataset", action="append", default=[], metavar="FOLDER:ENCODING:MPP|SCALES.csv", help="images/ + masks/ dataset, at one scale or each image at its own (a stem,metres_per_pixel table); repeatable")
    train.add_argument("--stanford", metavar="DIR", help="also train on the Stanford campus frames and Y-Net's maps of them (../shared/data/stanford_drone)")
    train.add_argument("--hold-out-place", action="append", default=[], metavar="PLACE", help="leave a Stanford place out (bookstore, deathCircle, gates, hyang, quad); repeatable")
    train.add_argument(
        "--campus-structure", choices=("building", "ignore", "high-risk"), default="building",
        help="what the maps' structure polygons teach: building (default); nothing (ignore), since one polygon draws walls, planters, courtyards and roofs alike; "
        "or high-risk, any of building, tree and obstacle",
    )
    train.add_argument(
        "--campus-terrain", choices=("soil", "grass-or-soil"), default="soil",
        help="what the maps' terrain (lawn and bare ground) teaches: soil (default), or either of grass and soil, as the network prefers",
    )
    train.add_argument(
        "--campus-tree", choices=("all", "foliage"), default="all",
        help="where the maps' trees (trees and shrub beds) teach tree: everywhere (default), or only where a pixel looks like foliage, "
        "so that a shrub bed's bare soil is not learnt as tree",
    )
    train.add_argument(
        "--campus-share", type=float, metavar="SHARE",
        help="share of the real samples drawn from the campus maps (default: as often as each other source)",
    )
    train.add_argument("--no-synthetic", action="store_true", help="do not train on the synthetic generator")
    train.add_argument("--widths", type=int, nargs="+", help="channels per U-Net level (default: five levels, 16 32 64 128 128)")
    train.add_argument("--input-hw", type=int, nargs=2, metavar=("H", "W"), help="the network's input size, divisible by 32 (default 192 320)")
    train.add_argument(
        "--encoder", choices=("scratch", "efficientnet-lite0"), default="scratch",
        help="scratch: the U-Net from random weights; efficientnet-lite0: ImageNet EfficientNet-Lite0 cut at stride 16 (needs the train extra)",
    )
    train.add_argument("--real-share", type=float, default=0.5, help="share of samples from real images (default 0.5)")
    train.add_argument(
        "--balance", choices=("source", "image"), default="source",
        help="how real images are drawn: each source (potsdam, semantic_drone, ...) as often as any other (default), "
        "or each image alike, as runs before this option did",
    )
    train.add_argument("--paste-share", type=float, default=0.5, help="share of samples given real vehicles cut from the real pairs (default 0.5; 0 for none)")
    train.add_argument("--woods", type=float, default=0.3, help="share of the synthetic scenes' lawn lots grown over with trees (default 0.3)")
    train.add_argument("--street-trees", type=float, default=0.5, help="chance of a street tree at each sidewalk slot of the synthetic scenes (default 0.5)")
    train.add_argument("--extra", action="append", default=[], metavar="FOLDER:ENCODING:MPP|SCALES.csv", help="like --dataset, but drawn for --extra-share of the real samples, whatever its size (pseudo-labels)")
    train.add_argument("--extra-share", type=float, default=0.3, help="share of the real samples drawn from --extra (default 0.3)")
    train.add_argument("--init", metavar="PRETRAINED.pt", help="start from weights written by riskland pretrain")
    train.add_argument("--finetune", metavar="MODEL.pt", help="start from this trained model, every weight of it (same widths, encoder and input; give --widths and --input-hw to match)")
    train.add_argument("--resume", action="store_true", help="go on from OUT/checkpoint.pt")
    train.set_defaults(func=_cmd_train)


def _cmd_pretrain(args: argparse.Namespace) -> int:
    from riskland.training.pretrain import PretrainConfig, pretrain

    images = _unlabelled(args.images)
    config = PretrainConfig(steps=args.steps, seed=args.seed, threads=args.threads, **({"widths": tuple(args.widths)} if args.widths else {}))
    losses = pretrain(config, args.out, images)
    print(f"{len(images)} images; loss {sum(losses[:20]) / min(20, len(losses)):.3f} -> {sum(losses[-20:]) / min(20, len(losses)):.3f}; wrote {args.out}")
    return 0


def add_pretrain(sub: argparse._SubParsersAction) -> None:
    pretrain = sub.add_parser("pretrain", help="self-supervised pretraining on unlabelled frames (masked-patch inpainting)")
    pretrain.add_argument("--out", required=True, metavar="PRETRAINED.pt", help="where to write the weights, for riskland train --init")
    pretrain.add_argument("--images", action="append", required=True, metavar="FOLDER:MPP", help="a folder of unlabelled images and their metres per pixel; repeatable")
    pretrain.add_argument("--steps", type=int, default=1500)
    pretrain.add_argument("--seed", type=int, default=0)
    pretrain.add_argument("--threads", type=int, default=2)
    pretrain.add_argument("--widths", type=int, nargs="+", help="channels per U-Net level, as riskland train will use")
    pretrain.set_defaults(func=_cmd_pretrain)


def _cmd_pseudo_label(args: argparse.Namespace) -> int:
    from pathlib import Path

    import cv2
    from tqdm import tqdm

    from riskland.training.pseudo_labels import pseudo_label
    from riskland.perception.torch_model import load_model

    if not 0.0 < args.confidence < 1.0:
        raise RisklandError(f"--confidence: must be within 0..1, got {args.confidence}")
    folders = [Path(spec.rpartition(":")[0]).name for spec in args.images]
    if len(set(folders)) < len(folders):
        raise RisklandError(f"--images: folders must have different names, each is written to OUT/NAME ({', '.join(folders)})")
    model, meta = load_model(args.model)
    images = _unlabelled(args.images)
    out = Path(args.out)
    kept, written = [], {}
    for item in tqdm(images, desc="pseudo-labelling", unit="image"):
        label = pseudo_label(model, meta, item.image, item.metres_per_pixel, args.gsd, args.confidence)
        folder, stem = item.name.split("/", 1)  # one dataset per --images folder: each has its scale
        for part, pixels in (("images", item.image), ("masks", label.labels)):
            (out / folder / part).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(out / folder / part / f"{stem}.png"), pixels)
        kept.append(label.kept)
        written[folder] = item.metres_per_pixel
    flags = " ".join(f"--extra {out / folder}:riskland:{mpp}" for folder, mpp in written.items())
    print(f"{len(images)} images, {100 * sum(kept) / len(kept):.0f}% of pixels kept; train on them with {flags}")
    return 0


def add_pseudo_label(sub: argparse._SubParsersAction) -> None:
    pseudo = sub.add_parser("pseudo-label", help="write a model's confident classes of unlabelled frames as training masks")
    pseudo.add_argument("model", help="a model file written by riskland train (model.pt)")
    pseudo.add_argument("--images", action="append", required=True, metavar="FOLDER:MPP", help="a folder of unlabelled images and their metres per pixel; repeatable")
    pseudo.add_argument("--out", required=True, help="folder for FOLDER/images/ and FOLDER/masks/ (riskland ids, 254 where unsure)")
    pseudo.add_argument("--confidence", type=float, default=0.9, help="keep pixels whose class probability reaches this (default 0.9)")
    pseudo.add_argument("--gsd", type=float, default=TRAINED_GSD_M, help=f"metres per network pixel to read the frames at (default {TRAINED_GSD_M}); masks keep the frames' pixels")
    pseudo.set_defaults(func=_cmd_pseudo_label)
