"""A Cityscapes-trained ESPNetv2, as a candidate pseudo-label teacher.

ESPNetv2 (Mehta et al., "ESPNetv2: A Light-weight, Power Efficient, and General Purpose CNN",
CVPR 2019) in plain torch, laid out so that the state_dicts of `../shared/pretrained/espnetv2/`
(sacmehta/EdgeNets, `model/segmentation/model_zoo/espnetv2/`, MIT) load with `strict=True`.
The attribute names below are therefore those of the original; the code is our own.

Layout: an EESP encoder (stride 2/4/8/16; the ImageNet net's stride-32 level and classifier are
dropped) and a bottom-up decoder of efficient pyramid-pooling blocks, each stage fused with the
encoder feature of its stride through a sigmoid-gated grouped 3x3 conv. 20 outputs: the 19
Cityscapes train ids, then background. Input is RGB / 255 normalised by ImageNet mean/std, at a
size that is a multiple of 16; `teacher_probs` takes care of both.

The teacher was trained on street-level views; `CITYSCAPES_TO_RISKLAND` says what its classes
mean for riskland, and `riskland evaluate --teacher` scores what it says about nadir frames as
any riskland model is scored (the model card has the answer: too little to teach from).
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from riskland.perception.classes import Cls, load_risk_table, risk_lut
from riskland.perception.model_meta import ModelError, ModelMeta
from riskland.perception.torch_model import read_torch_file
from riskland.perception.encodings import IGNORE, IndexEncoding

_C = Cls

CITYSCAPES_CLASSES: tuple[str, ...] = (
    "road", "sidewalk", "building", "wall", "fence", "pole", "traffic light", "traffic sign",
    "vegetation", "terrain", "sky", "person", "rider", "car", "truck", "bus", "train",
    "motorcycle", "bicycle", "background",
)

# Cityscapes vegetation is mostly trees and hedges; terrain is grass and soil beside the road.
CITYSCAPES = IndexEncoding(
    "Cityscapes (ESPNetv2 teacher)",
    (
        ("road", _C.PAVED), ("sidewalk", _C.SIDEWALK), ("building", _C.BUILDING), ("wall", _C.BUILDING),
        ("fence", _C.OBSTACLE), ("pole", _C.OBSTACLE), ("traffic light", _C.OBSTACLE), ("traffic sign", _C.OBSTACLE),
        ("vegetation", _C.TREE), ("terrain", _C.GRASS), ("sky", IGNORE), ("person", _C.PERSON), ("rider", _C.PERSON),
        ("car", _C.VEHICLE), ("truck", _C.VEHICLE), ("bus", _C.VEHICLE), ("train", _C.VEHICLE),
        ("motorcycle", _C.BIKE), ("bicycle", _C.BIKE), ("background", IGNORE),
    ),
)
CITYSCAPES_TO_RISKLAND: dict[int, int] = {i: int(target) for i, (_, target) in enumerate(CITYSCAPES.classes)}
"""Cityscapes output id (0..19) → riskland class id or IGNORE."""

NUM_CLASSES = len(CITYSCAPES_CLASSES)
STRIDE = 16
MEAN_RGB = (0.485, 0.456, 0.406)
STD_RGB = (0.229, 0.224, 0.225)

# Encoder widths at strides 2, 4, 8, 16 for each width scale s (EdgeNets' espnetv2 config).
WIDTHS: dict[float, tuple[int, int, int, int]] = {
    0.5: (16, 32, 64, 128),
    1.0: (32, 64, 128, 256),
    1.25: (32, 80, 160, 320),
    1.5: (32, 96, 192, 384),
    2.0: (32, 128, 256, 512),
}
_BRANCHES = 4
_REINF = 3  # channels of the input-reinforcement path
_REPEATS = (3, 7)  # EESP blocks after the stride-8 and stride-16 down-samplers
_RECEPTIVE_LIMIT = (13, 11, 9, 7)  # largest effective kernel per level


# ---------------------------------------------------------------- encoder pieces (base_net.*)


class _ConvBnAct(nn.Module):
    """conv → BN → PReLU, as `conv`, `bn`, `act` (the encoder's naming)."""

    def __init__(self, cin: int, cout: int, k: int, stride: int = 1, groups: int = 1) -> None:
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, k, stride, (k - 1) // 2, bias=False, groups=groups)
        self.bn = nn.BatchNorm2d(cout)
        self.act = nn.PReLU(cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))


class _ConvBn(nn.Module):
    def __init__(self, cin: int, cout: int, k: int, groups: int = 1) -> None:
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, k, 1, (k - 1) // 2, bias=False, groups=groups)
        self.bn = nn.BatchNorm2d(cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.bn(self.conv(x))


class _BnAct(nn.Module):
    def __init__(self, c: int) -> None:
        super().__init__()
        self.bn = nn.BatchNorm2d(c)
        self.act = nn.PReLU(c)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(x))


class _DilatedDW(nn.Module):
    def __init__(self, c: int, stride: int, dilation: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c, c, 3, stride, dilation, dilation=dilation, groups=c, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x)


def _dilations(branches: int, receptive_limit: int) -> list[int]:
    """Branch i has a 3+2i effective kernel, or 3 past the level's limit; ascending order."""
    sizes = sorted(k if k <= receptive_limit else 3 for k in (3 + 2 * i for i in range(branches)))
    return [(k - 1) // 2 for k in sizes]


class EESP(nn.Module):
    """Reduce (grouped 1x1) → split into dilated depthwise branches with hierarchical sums →
    merge (BN-PReLU, grouped 1x1) → residual (when shapes agree) → PReLU. With `strided`, the
    branches have stride 2 and the block returns the merged map unthresholded, for `DownSampler`."""

    def __init__(self, cin: int, cout: int, receptive_limit: int, strided: bool = False, branches: int = _BRANCHES) -> None:
        super().__init__()
        width = cout // branches
        if width * branches != cout:
            raise ValueError(f"EESP output width {cout} is not a multiple of {branches} branches")
        self.strided = strided
        self.proj_1x1 = _ConvBnAct(cin, width, 1, groups=branches)
        self.spp_dw = nn.ModuleList(_DilatedDW(width, 2 if strided else 1, d) for d in _dilations(branches, receptive_limit))
        self.conv_1x1_exp = _ConvBn(cout, cout, 1, groups=branches)
        self.br_after_cat = _BnAct(cout)
        self.module_act = nn.PReLU(cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        reduced = self.proj_1x1(x)
        outs = [self.spp_dw[0](reduced)]
        for branch in self.spp_dw[1:]:
            outs.append(branch(reduced) + outs[-1])
        merged = self.conv_1x1_exp(self.br_after_cat(torch.cat(outs, 1)))
        if self.strided:
            return merged
        if merged.shape == x.shape:
            merged = merged + x
        return self.module_act(merged)


class DownSampler(nn.Module):
    """Halves the resolution: [avg-pool(x), strided EESP(x)] plus a projection of the input image
    pooled down to the same size (input reinforcement), then PReLU."""

    def __init__(self, cin: int, cout: int, receptive_limit: int) -> None:
        super().__init__()
        self.eesp = EESP(cin, cout - cin, receptive_limit, strided=True)
        self.inp_reinf = nn.Sequential(_ConvBnAct(3, _REINF, 3), _ConvBn(_REINF, cout, 1))
        self.act = nn.PReLU(cout)

    def forward(self, x: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        pooled = F.avg_pool2d(x, 3, 2, 1)
        out = torch.cat([pooled, self.eesp(x)], 1)
        while image.shape[2] != pooled.shape[2]:
            image = F.avg_pool2d(image, 3, 2, 1)
        return self.act(out + self.inp_reinf(image))


class EESPEncoder(nn.Module):
    """ESPNetv2's ImageNet backbone up to stride 16 (`base_net.*`)."""

    def __init__(self, widths: tuple[int, int, int, int]) -> None:
        super().__init__()
        c1, c2, c3, c4 = widths
        self.widths = widths
        self.level1 = _ConvBnAct(3, c1, 3, stride=2)
        self.level2_0 = DownSampler(c1, c2, _RECEPTIVE_LIMIT[0])
        self.level3_0 = DownSampler(c2, c3, _RECEPTIVE_LIMIT[1])
        self.level3 = nn.ModuleList(EESP(c3, c3, _RECEPTIVE_LIMIT[2]) for _ in range(_REPEATS[0]))
        self.level4_0 = DownSampler(c3, c4, _RECEPTIVE_LIMIT[2])
        self.level4 = nn.ModuleList(EESP(c4, c4, _RECEPTIVE_LIMIT[3]) for _ in range(_REPEATS[1]))

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, ...]:
        l1 = self.level1(image)
        l2 = self.level2_0(l1, image)
        l3 = self.level3_0(l2, image)
        for block in self.level3:
            l3 = block(l3)
        l4 = self.level4_0(l3, image)
        for block in self.level4:
            l4 = block(l4)
        return l1, l2, l3, l4


# ---------------------------------------------------------------- decoder pieces (cbr/br naming)


class _CBR(nn.Module):
    def __init__(self, cin: int, cout: int, k: int, groups: int = 1) -> None:
        super().__init__()
        self.cbr = nn.Sequential(nn.Conv2d(cin, cout, k, 1, (k - 1) // 2, bias=False, groups=groups), nn.BatchNorm2d(cout), nn.PReLU(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.cbr(x)


class _BR(nn.Module):
    def __init__(self, c: int) -> None:
        super().__init__()
        self.br = nn.Sequential(nn.BatchNorm2d(c), nn.PReLU(c))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.br(x)


class _Shuffle(nn.Module):
    def __init__(self, groups: int) -> None:
        super().__init__()
        self.groups = groups

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, c, h, w = x.shape
        return x.view(n, self.groups, c // self.groups, h, w).transpose(1, 2).reshape(n, c, h, w)


class EfficientPyrPool(nn.Module):
    """Project to a few channels, run one depthwise 3x3 at each of five scales (resampled there
    and back), then BN-PReLU, channel shuffle, a grouped 3x3 back to the projection width and a
    1x1 to the output width (with BN-PReLU, except in the last block, which has a bias instead)."""

    SCALES = (2.0, 1.5, 1.0, 0.5, 0.1)

    def __init__(self, cin: int, proj: int, cout: int, last: bool = False) -> None:
        super().__init__()
        n = len(self.SCALES)
        self.projection_layer = _CBR(cin, proj, 1)
        self.stages = nn.ModuleList(nn.Conv2d(proj, proj, 3, 1, 1, bias=False, groups=proj) for _ in self.SCALES)
        self.merge_layer = nn.Sequential(_BR(proj * n), _Shuffle(n), _CBR(proj * n, proj, 3, groups=proj), nn.Conv2d(proj, cout, 1, bias=last))
        self.last = last
        if not last:
            self.br = _BR(cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.projection_layer(x)
        h, w = x.shape[2:]
        outs = []
        for scale, stage in zip(self.SCALES, self.stages):
            size = (max(5, math.ceil(h * scale)), max(5, math.ceil(w * scale)))
            if scale < 1.0:
                y = F.interpolate(stage(F.adaptive_avg_pool2d(x, size)), (h, w), mode="bilinear", align_corners=True)
            elif scale > 1.0:
                y = F.adaptive_avg_pool2d(stage(F.interpolate(x, size, mode="bilinear", align_corners=True)), (h, w))
            else:
                y = stage(x)
            outs.append(y)
        out = self.merge_layer(torch.cat(outs, 1))
        return out if self.last else self.br(out)


class EfficientPWConv(nn.Module):
    """Grouped 3x3 projection of an encoder feature, gated per channel by a sigmoid of its mean."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.wt_layer = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Conv2d(cin, cout, 1, bias=False), nn.Sigmoid())
        self.expansion_layer = _CBR(cin, cout, 3, groups=math.gcd(cin, cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.expansion_layer(x) * self.wt_layer(x)


class ESPNetv2Seg(nn.Module):
    """ESPNetv2 segmentation network; logits (N×20×H×W) at the input size for a normalised RGB
    batch whose height and width are multiples of 16."""

    def __init__(self, widths: tuple[int, int, int, int] = WIDTHS[2.0], classes: int = NUM_CLASSES, dec_base: int = 16) -> None:
        super().__init__()
        c1, c2, c3, c4 = widths
        d1, d2, d3 = 4 * dec_base, 3 * dec_base, 2 * dec_base
        proj = min(classes // 2, dec_base)
        self.widths = widths
        self.base_net = EESPEncoder(widths)
        self.bu_dec_l1 = EfficientPyrPool(c4, proj, d1)
        self.bu_dec_l2 = EfficientPyrPool(d1, proj, d2)
        self.bu_dec_l3 = EfficientPyrPool(d2, proj, d3)
        self.bu_dec_l4 = EfficientPyrPool(d3, proj, classes, last=True)
        self.merge_enc_dec_l2 = EfficientPWConv(c3, d1)
        self.merge_enc_dec_l3 = EfficientPWConv(c2, d2)
        self.merge_enc_dec_l4 = EfficientPWConv(c1, d3)
        self.bu_br_l2 = nn.Sequential(nn.BatchNorm2d(d1), nn.PReLU(d1))
        self.bu_br_l3 = nn.Sequential(nn.BatchNorm2d(d2), nn.PReLU(d2))
        self.bu_br_l4 = nn.Sequential(nn.BatchNorm2d(d3), nn.PReLU(d3))

    @staticmethod
    def _up(x: torch.Tensor) -> torch.Tensor:
        return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[2] % STRIDE or x.shape[3] % STRIDE:
            raise ValueError(f"ESPNetv2 input must be a multiple of {STRIDE} in height and width, got {tuple(x.shape[2:])}")
        l1, l2, l3, l4 = self.base_net(x)
        out = self.bu_dec_l1(l4)
        out = self.bu_dec_l2(self.bu_br_l2(self._up(out) + self.merge_enc_dec_l2(l3)))
        out = self.bu_dec_l3(self.bu_br_l3(self._up(out) + self.merge_enc_dec_l3(l2)))
        out = self.bu_dec_l4(self.bu_br_l4(self._up(out) + self.merge_enc_dec_l4(l1)))
        return F.interpolate(out, size=x.shape[2:], mode="bilinear", align_corners=True)


def _widths_of(state: dict, path: Path) -> tuple[int, int, int, int]:
    try:
        widths = (
            state["base_net.level1.conv.weight"].shape[0],
            state["base_net.level2_0.act.weight"].shape[0],
            state["base_net.level3_0.act.weight"].shape[0],
            state["base_net.level4_0.act.weight"].shape[0],
        )
        classes = state["bu_dec_l4.merge_layer.3.weight"].shape[0]
    except (KeyError, AttributeError, IndexError):
        raise ModelError(f"{path}: not an ESPNetv2 segmentation state_dict (no base_net/bu_dec_l4 weights)") from None
    if classes != NUM_CLASSES:
        raise ModelError(f"{path}: ESPNetv2 with {classes} outputs, but the Cityscapes teacher has {NUM_CLASSES}")
    return tuple(int(w) for w in widths)  # type: ignore[return-value]


def load_teacher(path: str | Path) -> ESPNetv2Seg:
    """The ESPNetv2 Cityscapes teacher in eval mode, its width scale read from the weights;
    a ModelError naming the file when it is missing or not such a state_dict."""
    path = Path(path)
    state = read_torch_file(path, "ESPNetv2 weights file")
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    if not isinstance(state, dict):
        raise ModelError(f"{path}: not an ESPNetv2 segmentation state_dict (holds a {type(state).__name__})")
    state = {k.removeprefix("module."): v for k, v in state.items()}
    model = ESPNetv2Seg(_widths_of(state, path))
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as err:
        raise ModelError(f"{path}: weights do not fit ESPNetv2 of widths {model.widths} ({str(err).splitlines()[0][:300]})") from None
    return model.eval()


def teacher_probs(model: nn.Module, image_bgr: np.ndarray, width: int | None = None, threads: int | None = None) -> np.ndarray:
    """Class probabilities (20×H×W float32) at the image's own size.

    With `width`, the image is first resized to that width (aspect kept), which sets the ground
    scale the network sees; the probabilities are resized back. The network input is padded by
    reflection to a multiple of 16 and cropped after."""
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
        raise ValueError(f"teacher_probs takes an H×W×3 BGR image, got shape {image_bgr.shape}")
    h0, w0 = image_bgr.shape[:2]
    image = image_bgr
    if width is not None and width != w0:
        height = max(1, round(h0 * width / w0))
        image = cv2.resize(image_bgr, (width, height), interpolation=cv2.INTER_AREA if width < w0 else cv2.INTER_LINEAR)
    h, w = image.shape[:2]
    rgb = image[..., ::-1].astype(np.float32) / 255.0
    rgb = (rgb - np.array(MEAN_RGB, np.float32)) / np.array(STD_RGB, np.float32)
    x = torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1)))[None]
    ph, pw = -h % STRIDE, -w % STRIDE
    if ph or pw:
        mode = "reflect" if ph < h and pw < w else "replicate"
        x = F.pad(x, (0, pw, 0, ph), mode=mode)
    previous = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        with torch.inference_mode():
            probs = torch.softmax(model(x)[0, :, :h, :w], 0)
            if (h, w) != (h0, w0):
                probs = F.interpolate(probs[None], size=(h0, w0), mode="bilinear", align_corners=False)[0]
    finally:
        if threads:
            torch.set_num_threads(previous)
    return probs.numpy()


def to_riskland(probs: np.ndarray, min_confidence: float = 0.0) -> np.ndarray:
    """Riskland class ids (H×W uint8) from teacher probabilities (20×H×W): the argmax mapped
    through CITYSCAPES_TO_RISKLAND, IGNORE where the top probability is below `min_confidence`."""
    labels = CITYSCAPES.lut()[probs.argmax(0).astype(np.uint8)]
    if min_confidence > 0:
        labels[probs.max(0) < min_confidence] = IGNORE
    return labels


class TeacherSegmenter:
    """The teacher read as a riskland segmenter, for `riskland evaluate --teacher`: each frame is
    resized to `width` (its Cityscapes training width), and sky and background, which have no
    riskland class, count as UNKNOWN ground."""

    def __init__(self, path: str | Path, risk_table: str | Path | None = None, width: int = 1024, threads: int = 2) -> None:
        self.model = load_teacher(path)
        self.width, self.threads = width, threads
        # evaluate cuts windows of this input's aspect at its ground scale
        self.meta = ModelMeta(input_hw=(width // 2, width), trained_on="cityscapes")
        self.lut = risk_lut(load_risk_table(risk_table))

    def classes_and_risk(self, image_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ids = to_riskland(teacher_probs(self.model, image_bgr, self.width, self.threads))
        ids[ids == IGNORE] = Cls.UNKNOWN
        return ids, cv2.LUT(ids, self.lut)
