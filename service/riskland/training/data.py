"""Training samples for the segmentation network: real labelled pairs, user datasets and the
synthetic generator, at the network's input size, with the augmentation drones need.

Every sample is a (BGR uint8 image, label) pair of the same size; labels are riskland class ids
or IGNORE. Real images are cut at a random ground scale, as a camera at a random altitude would
see them, and turned by a random heading; synthetic views are rendered through the scene camera
with a random pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from riskland.emulation.scene_camera import SceneCamera
from riskland.emulation.synthetic import SyntheticSpec, generate_scene
from riskland.errors import RisklandError
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import NO_GROUND, Cls
from riskland.perception.encodings import ENCODINGS, IGNORE, ISPRS, LOVEDA
from riskland.training.label_sets import GRASS_OR_SOIL
from riskland.training.scales import check_covers, read_scales

_IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp"}


@dataclass(frozen=True)
class LabelledImage:
    name: str
    image: np.ndarray  # BGR uint8
    labels: np.ndarray  # riskland ids or IGNORE
    metres_per_pixel: float

    @property
    def source(self) -> str:
        """The dataset it came from: the first part of its name (potsdam, semantic_drone, ...)."""
        return self.name.split("/")[0]


def _natural_from_irrg(image: np.ndarray) -> np.ndarray:
    """Near-natural colour from IR-R-G false colour (stored as B=G, G=R, R=IR): drop the infrared,
    keep red and green, and stand green in for the missing blue. Grey would keep the infrared's
    bright vegetation, which in natural colour is dark."""
    green, red = image[..., 0], image[..., 1]
    return np.dstack([green, green, red])


def _read_pair(image_path: Path, mask_path: Path, to_internal: Callable[[np.ndarray], np.ndarray], false_colour: bool = False) -> tuple[np.ndarray, np.ndarray]:
    image = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
    mask = cv2.imread(str(mask_path), cv2.IMREAD_UNCHANGED)
    if image is None or mask is None:
        raise RisklandError(f"cannot read {image_path if image is None else mask_path}")
    if mask.ndim == 3:
        mask = cv2.cvtColor(mask, cv2.COLOR_BGR2RGB)
    if mask.shape[:2] != image.shape[:2]:
        raise RisklandError(f"{mask_path}: mask is {mask.shape[1::-1]}, image {image.shape[1::-1]}")
    if false_colour:
        image = _natural_from_irrg(image)
    try:
        return image, to_internal(mask)
    except ValueError as err:
        raise RisklandError(f"{mask_path}: {err}") from None


def load_real_pairs(root: str | Path, exclude: tuple[str, ...] = ()) -> list[LabelledImage]:
    """The labelled crops of `../shared/data/real_pairs` (Potsdam, Vaihingen in near-natural
    colour, LoveDA)."""
    root = Path(root)
    sources = [("potsdam", ISPRS, 0.05, False), ("vaihingen", ISPRS, 0.09, True), ("loveda", LOVEDA, 0.3, False)]
    pairs = []
    for folder, encoding, mpp, false_colour in sources:
        for image_path in sorted((root / folder / "img_dir").glob("*.png")):
            name = f"{folder}/{image_path.stem}"
            if name in exclude or folder in exclude:
                continue
            image, labels = _read_pair(image_path, root / folder / "ann_dir" / image_path.name, encoding.to_internal, false_colour)
            pairs.append(LabelledImage(name, image, labels, mpp))
    if not pairs and not exclude:
        raise RisklandError(f"{root}: no real pairs found (expected potsdam/, vaihingen/, loveda/ with img_dir/ and ann_dir/)")
    return pairs


# (images folder, masks folder) as each dataset ships them; "images/ + masks/" fits any encoding.
LAYOUTS: dict[str, tuple[str, str]] = {
    "sdd": ("original_images", "label_images_semantic"),
    "udd5": ("src", "gt"),
    "udd6": ("src", "gt"),
    "uavid": ("Images", "Labels"),
    "aeroscapes": ("JPEGImages", "SegmentationClass"),
    "floodnet": ("org-img", "label-img"),
}
_MASK_SUFFIXES = ("", "_lab", "_label", "_mask", "_gt")


def _folder_pairs(root: Path, encoding: str) -> list[tuple[Path, Path]]:
    names = [("images", "masks")] + ([LAYOUTS[encoding]] if encoding in LAYOUTS else [])
    found = []
    for base in [root, *sorted(p for p in root.rglob("*") if p.is_dir())]:
        for images, masks in names:
            if (base / images).is_dir() and (base / masks).is_dir():
                found.append((base / images, base / masks))
    return found


def load_image_mask_folder(root: str | Path, encoding: str, metres_per_pixel: float | Path) -> list[LabelledImage]:
    """A user dataset in `images/ + masks/`, or in its own layout (Semantic Drone Dataset, UDD,
    UAVid, AeroScapes, FloodNet: `LAYOUTS`), anywhere under `root`. Masks are matched by stem,
    allowing a suffix such as FloodNet's `_lab`, and read in one of the known encodings.
    `metres_per_pixel` is one scale for every image, or the path of a scale table (`scales.py`)
    that gives each image its own."""
    root = Path(root)
    if encoding not in ENCODINGS:
        raise RisklandError(f"{root}: unknown encoding {encoding!r} (known: {', '.join(ENCODINGS)})")
    folders = _folder_pairs(root, encoding)
    if not folders:
        expected = " or ".join(f"{a}/ + {b}/" for a, b in [("images", "masks")] + ([LAYOUTS[encoding]] if encoding in LAYOUTS else []))
        raise RisklandError(f"{root}: expected {expected}")
    pairs = []
    for images, masks in folders:
        by_stem = {p.stem: p for p in masks.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES}
        for image_path in sorted(p for p in images.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES):
            mask = next((by_stem[image_path.stem + s] for s in _MASK_SUFFIXES if image_path.stem + s in by_stem), None)
            if mask is None:
                raise RisklandError(f"{image_path}: no mask named {image_path.stem}.* in {masks}")
            image, labels = _read_pair(image_path, mask, ENCODINGS[encoding].to_internal)
            pairs.append(LabelledImage(f"{root.name}/{image_path.stem}", image, labels, 0.0))
    if not pairs:
        raise RisklandError(f"{root}: no images")
    if isinstance(metres_per_pixel, Path):
        scales = read_scales(metres_per_pixel)
        stems = [p.name.split("/", 1)[1] for p in pairs]
        check_covers(metres_per_pixel, scales, stems)
        return [replace(p, metres_per_pixel=scales[stem]) for p, stem in zip(pairs, stems)]
    return [replace(p, metres_per_pixel=metres_per_pixel) for p in pairs]


def load_unlabelled(folder: str | Path, metres_per_pixel: float) -> list[LabelledImage]:
    """Every image in `folder`, at one ground scale, with no labels (all IGNORE)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RisklandError(f"{folder}: no such folder")
    images = []
    for path in sorted(p for p in folder.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise RisklandError(f"cannot read {path}")
        images.append(LabelledImage(f"{folder.name}/{path.stem}", image, np.full(image.shape[:2], IGNORE, np.uint8), metres_per_pixel))
    if not images:
        raise RisklandError(f"{folder}: no images")
    return images


@dataclass(frozen=True)
class SampleSpec:
    input_hw: tuple[int, int] = (192, 320)
    # The ground scale the network sees: 2 to 60 m up, with a 640-wide camera and a 320-wide input.
    gsd_m: tuple[float, float] = (0.012, 0.35)
    hfov_deg: float = 82.1


def _gsd_sample(rng: np.random.Generator, spec: SampleSpec) -> float:
    lo, hi = spec.gsd_m
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))  # as many low views as high


def real_sample(
    pair: LabelledImage, spec: SampleSpec, rng: np.random.Generator, gsd_m: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A rotated crop of a real image at a ground scale of `gsd_m` (random when None)."""
    h, w = spec.input_hw
    zoom = pair.metres_per_pixel / (gsd_m or _gsd_sample(rng, spec))  # output px per source px
    angle = rng.uniform(-180.0, 180.0)
    ih, iw = pair.labels.shape
    centre = (rng.uniform(0, iw), rng.uniform(0, ih))
    m = cv2.getRotationMatrix2D(centre, angle, zoom)
    m[:, 2] += (w / 2 - centre[0], h / 2 - centre[1])
    image = cv2.warpAffine(pair.image, m, (w, h), flags=cv2.INTER_AREA if zoom < 1 else cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
    labels = cv2.warpAffine(pair.labels, m, (w, h), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REFLECT_101)
    return image, labels


@dataclass
class SyntheticViews:
    """Random camera views of a pool of synthetic scenes, made as they are first needed."""

    spec: SampleSpec
    pool_size: int = 8
    seed: int = 0
    # More canopy than the built-in scene: real frames hold woods and street trees.
    woods: float = 0.3
    street_trees: float = 0.5
    _scenes: list = field(default_factory=list)

    def sample(self, rng: np.random.Generator, gsd_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """A view from a random pose, `gsd_m` metres per pixel below the camera (random when None)."""
        h, w = self.spec.input_hw
        index = int(rng.integers(self.pool_size))
        while len(self._scenes) <= index:
            k = len(self._scenes)
            scene_rng = np.random.default_rng(self.seed * 1000 + k)
            mpp = float(scene_rng.uniform(0.04, 0.1))
            spec = SyntheticSpec(
                size_px=1536, metres_per_pixel=mpp, pedestrians=120, moving_cars=30, bikes=15, duration_s=60.0,
                woods=self.woods, street_trees=self.street_trees,
            )
            self._scenes.append(generate_scene(self.seed * 1000 + k, spec))
        scene = self._scenes[index]
        camera = CameraModel(w, h, self.spec.hfov_deg)
        altitude = (gsd_m or _gsd_sample(rng, self.spec)) * camera.fx
        half = [e / 2 - 10 for e in scene.extent_m]
        tilt = math.radians(8)
        pose = Pose(rng.uniform(-half[0], half[0]), rng.uniform(-half[1], half[1]), -altitude, rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt), rng.uniform(-math.pi, math.pi))
        view = SceneCamera(scene, camera).render(pose, float(rng.uniform(0, 60)))
        labels = view.labels.copy()
        labels[labels == NO_GROUND] = IGNORE
        return view.image, labels


@dataclass(frozen=True)
class Cutout:
    """One real object cut out of a labelled image, to paste into other samples."""

    image: np.ndarray  # BGR, the object's bounding box
    mask: np.ndarray  # uint8 0/255, the object's pixels
    cls: int
    metres_per_pixel: float


_PASTE_CLASSES = (Cls.VEHICLE, Cls.PERSON, Cls.BIKE)
# Open ground a pasted object may stand on; cars on roofs would teach the wrong context.
_PASTE_GROUND = np.array([Cls.PAVED, Cls.SIDEWALK, Cls.GRASS, Cls.SOIL, GRASS_OR_SOIL], np.uint8)


def cut_objects(pairs: list[LabelledImage], area_m2: tuple[float, float] = (0.15, 60.0)) -> list[Cutout]:
    """Every whole vehicle, person and bike of the labelled images (objects cut by the image's
    edge, and blobs outside `area_m2`, are left out)."""
    cutouts = []
    for pair in pairs:
        ih, iw = pair.labels.shape
        for cls in _PASTE_CLASSES:
            count, components, stats, _ = cv2.connectedComponentsWithStats((pair.labels == cls).astype(np.uint8), connectivity=8)
            for i in range(1, count):
                x, y, w, h, area = (int(v) for v in stats[i])
                if not area_m2[0] <= area * pair.metres_per_pixel**2 <= area_m2[1] or x == 0 or y == 0 or x + w == iw or y + h == ih:
                    continue
                box = (slice(y, y + h), slice(x, x + w))
                mask = np.where(components[box] == i, 255, 0).astype(np.uint8)
                cutouts.append(Cutout(pair.image[box].copy(), mask, int(cls), pair.metres_per_pixel))
    return cutouts


def paste_objects(
    image: np.ndarray, labels: np.ndarray, cutouts: list[Cutout], gsd_m: float, rng: np.random.Generator, count: int
) -> None:
    """Paste `count` random cutouts, scaled to `gsd_m`, turned, recoloured and feathered, onto
    open ground of the sample (in place)."""
    h, w = labels.shape
    ground = np.flatnonzero(np.isin(labels, _PASTE_GROUND))
    if not cutouts or ground.size == 0:
        return
    for _ in range(count):
        cut = cutouts[int(rng.integers(len(cutouts)))]
        ch, cw = cut.mask.shape
        m = cv2.getRotationMatrix2D((cw / 2, ch / 2), rng.uniform(-180.0, 180.0), cut.metres_per_pixel / gsd_m * rng.uniform(0.9, 1.1))
        cos, sin = abs(m[0, 0]), abs(m[0, 1])
        ow, oh = int(ch * sin + cw * cos) + 2, int(ch * cos + cw * sin) + 2
        if min(ow, oh) < 3 or ow >= w or oh >= h:
            continue
        m[:, 2] += (ow / 2 - cw / 2, oh / 2 - ch / 2)
        patch = cv2.warpAffine(cut.image, m, (ow, oh), flags=cv2.INTER_AREA if m[0, 0] ** 2 + m[0, 1] ** 2 < 1 else cv2.INTER_LINEAR)
        alpha = cv2.warpAffine(cut.mask, m, (ow, oh), flags=cv2.INTER_LINEAR)
        centre = int(ground[int(rng.integers(ground.size))])
        y = int(np.clip(centre // w - oh // 2, 0, h - oh))
        x = int(np.clip(centre % w - ow // 2, 0, w - ow))
        # A car's colour says little about it being a car: vary it.
        colour = patch.astype(np.float32) * rng.uniform(0.6, 1.4, 3).astype(np.float32)
        a = (alpha.astype(np.float32) / 255.0)[..., None]
        region = image[y : y + oh, x : x + ow]
        region[:] = np.clip(a * colour + (1.0 - a) * region, 0, 255).astype(np.uint8)
        labels[y : y + oh, x : x + ow][alpha > 127] = cut.cls


def augment(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Light, colour (now and then none), blur, sensor noise and JPEG: the ways a drone's frames differ."""
    out = image.astype(np.float32)
    out = out * rng.uniform(0.7, 1.3) + rng.uniform(-20, 20)  # exposure
    grey = out.mean(axis=2, keepdims=True)
    out = grey + (out - grey) * rng.uniform(0.5, 1.5)  # saturation
    out *= rng.uniform(0.88, 1.12, 3).astype(np.float32)  # white balance
    if rng.random() < 0.3:
        out += rng.normal(0, rng.uniform(2, 10), out.shape).astype(np.float32)
    out = np.clip(out, 0, 255).astype(np.uint8)
    if rng.random() < 0.15:  # grey and false-colour cameras exist; brightness carries over
        out = cv2.cvtColor(cv2.cvtColor(out, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
    if rng.random() < 0.3:
        out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.5, 1.5))
    if rng.random() < 0.4:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(30, 90))])
        out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    return out


BALANCES = ("source", "image")


def _by_source(images: list[LabelledImage], balance: str) -> list[list[LabelledImage]]:
    """The images as the groups a draw picks from uniformly: one per source, or one of all."""
    if balance == "image" or not images:
        return [images]
    groups: dict[str, list[LabelledImage]] = {}
    for image in images:
        groups.setdefault(image.source, []).append(image)
    return list(groups.values())


def _group_odds(groups: list[list[LabelledImage]], shares: Mapping[str, float], balance: str) -> np.ndarray | None:
    """How often each group is drawn: the sources named in `shares` that share of the draws,
    the others the rest alike. None without shares, so that the draw stays the uniform one that
    earlier runs replay."""
    if not shares:
        return None
    if balance != "source":
        raise RisklandError(f"source shares ({', '.join(shares)}) need balance='source', not {balance!r}")
    present = {group[0].source for group in groups if group}
    for source, share in shares.items():
        if source not in present:
            raise RisklandError(f"share of {source}: no {source} images to draw (there are {', '.join(sorted(present)) or 'none'})")
        if not 0.0 < share <= 1.0:
            raise RisklandError(f"share of {source}: must be within 0..1 and above 0, got {share}")
    named = sum(shares.values())
    rest = [group for group in groups if group[0].source not in shares]
    if named > 1.0 + 1e-9 or (not rest and abs(named - 1.0) > 1e-9):
        others = f"the other {len(rest)} sources" if rest else "no other source"
        raise RisklandError(f"source shares add up to {named:g}, leaving {1.0 - named:g} of the real samples to {others}")
    odds = [shares.get(group[0].source, (1.0 - named) / max(1, len(rest))) for group in groups]
    return np.asarray(odds) / np.sum(odds)


def samples(
    real: list[LabelledImage],
    synthetic: SyntheticViews | None,
    spec: SampleSpec,
    seed: int,
    real_share: float = 0.5,
    cutouts: list[Cutout] | None = None,
    paste_share: float = 0.5,
    extra: list[LabelledImage] | None = None,
    extra_share: float = 0.0,
    balance: str = "source",
    source_shares: Mapping[str, float] | None = None,
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """An endless, seeded stream of augmented samples, `real_share` of them from real images and
    `paste_share` of them with up to six real `cutouts` pasted in. Of the real samples,
    `extra_share` come from the `extra` images (such as pseudo-labelled ones), so that many of
    them cannot crowd out a few labelled pairs. With `balance="source"` each source
    (`LabelledImage.source`) is drawn as often as any other, then an
    image within it; with "image" every image is drawn alike, so a source of hundreds of chips
    crowds out one of a single crop. `source_shares` fixes the share of the real samples that
    named sources make (say {"stanford": 0.15}); the other sources share the rest alike."""
    if balance not in BALANCES:
        raise RisklandError(f"balance: expected one of {', '.join(BALANCES)}, got {balance!r}")
    rng = np.random.default_rng(seed)
    if not real and not extra and synthetic is None:
        raise RisklandError("no training data: give real pairs, a dataset, or the synthetic generator")
    real_groups, extra_groups = _by_source(real or [], balance), _by_source(extra or [], balance)
    real_odds = _group_odds(real_groups, source_shares or {}, balance)
    while True:
        gsd = _gsd_sample(rng, spec)
        if (real or extra) and (synthetic is None or rng.random() < real_share):
            groups = extra_groups if extra and (not real or rng.random() < extra_share) else real_groups
            # A single group draws nothing, so balance="image" replays the streams of earlier runs.
            if groups is real_groups and real_odds is not None:
                group = groups[int(rng.choice(len(groups), p=real_odds))]
            else:
                group = groups[int(rng.integers(len(groups)))] if len(groups) > 1 else groups[0]
            image, labels = real_sample(group[int(rng.integers(len(group)))], spec, rng, gsd)
        else:
            image, labels = synthetic.sample(rng, gsd)  # type: ignore[union-attr]
        if cutouts and rng.random() < paste_share:
            paste_objects(image, labels, cutouts, gsd, rng, int(rng.integers(1, 7)))
        if rng.random() < 0.5:
            image, labels = image[:, ::-1], labels[:, ::-1]
        yield augment(np.ascontiguousarray(image), rng), np.ascontiguousarray(labels)
