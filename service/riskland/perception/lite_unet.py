"""A U-Net whose encoder is EfficientNet-Lite0 cut at stride 16, so that it can start from
ImageNet weights (`training/imagenet.py` loads them; flight needs only this file and the ONNX).

The encoder is the stem and blocks 0–10 of EfficientNet-Lite0 (Tan and Le, 2019: ReLU6, no
squeeze-excite), 0.70 M parameters, its modules named as in the `efficientnet-lite-pytorch`
state_dict. 1×1 projections feed its stride-4, -8 and -16 features to the same decoder blocks as
the scratch U-Net's; bilinear upsampling brings the logits back to the input's size. Stride-2
layers pad as TensorFlow's "same" does on even sizes, one pixel more on the far side, so that the
ImageNet weights see what they were trained on (a symmetric pad shifts every feature by an input
pixel per stride-2 layer).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from riskland.perception.unet import DoubleConv

# (expand ratio, kernel, stride, in, out) of EfficientNet-Lite0's blocks 0–10.
LITE0_BLOCKS = (
    (1, 3, 1, 32, 16),
    (6, 3, 2, 16, 24), (6, 3, 1, 24, 24),
    (6, 5, 2, 24, 40), (6, 5, 1, 40, 40),
    (6, 3, 2, 40, 80), (6, 3, 1, 80, 80), (6, 3, 1, 80, 80),
    (6, 5, 1, 80, 112), (6, 5, 1, 112, 112), (6, 5, 1, 112, 112),
)
SKIPS = {2: 4, 4: 8, 10: 16}  # block index → the stride its output is at
DECODER_WIDTHS = (32, 64, 128)  # at strides 4, 8, 16
_BN_EPS = 1e-3  # TensorFlow's, which the ImageNet statistics were taken with


def _bn(channels: int) -> nn.BatchNorm2d:
    return nn.BatchNorm2d(channels, eps=_BN_EPS)


def _same_pad(kernel: int, stride: int) -> nn.Module:
    """TensorFlow's "same" padding for an input size divisible by the stride."""
    total = max(kernel - stride, 0)
    return nn.ZeroPad2d((total // 2, total - total // 2, total // 2, total - total // 2))


class MBConv(nn.Module):
    """Inverted residual: 1×1 expansion, k×k depthwise, 1×1 projection; identity skip when the
    shape allows."""

    def __init__(self, expand: int, kernel: int, stride: int, c_in: int, c_out: int) -> None:
        super().__init__()
        mid = c_in * expand
        if expand != 1:
            self._expand_conv = nn.Conv2d(c_in, mid, 1, bias=False)
            self._bn0 = _bn(mid)
        self._pad = _same_pad(kernel, stride)
        self._depthwise_conv = nn.Conv2d(mid, mid, kernel, stride, groups=mid, bias=False)
        self._bn1 = _bn(mid)
        self._project_conv = nn.Conv2d(mid, c_out, 1, bias=False)
        self._bn2 = _bn(c_out)
        self.expand = expand
        self.residual = stride == 1 and c_in == c_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu6(self._bn0(self._expand_conv(x))) if self.expand != 1 else x
        y = self._bn2(self._project_conv(F.relu6(self._bn1(self._depthwise_conv(self._pad(y))))))
        return x + y if self.residual else y


class Lite0Encoder(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self._pad = _same_pad(3, 2)
        self._conv_stem = nn.Conv2d(3, 32, 3, 2, bias=False)
        self._bn0 = _bn(32)
        self._blocks = nn.ModuleList(MBConv(*spec) for spec in LITE0_BLOCKS)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """The features at strides 4, 8 and 16."""
        y = F.relu6(self._bn0(self._conv_stem(self._pad(x))))
        out = []
        for i, block in enumerate(self._blocks):
            y = block(y)
            if i in SKIPS:
                out.append(y)
        return out


def _project(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))


class LiteUNet(nn.Module):
    """Logits for `num_classes` at the input's resolution; any input size divisible by 16."""

    def __init__(self, num_classes: int) -> None:
        super().__init__()
        self.num_classes = num_classes
        self.encoder = Lite0Encoder()
        skip_channels = [LITE0_BLOCKS[i][4] for i in SKIPS]
        self.project = nn.ModuleList(_project(c, w) for c, w in zip(skip_channels, DECODER_WIDTHS))
        self.up = nn.ModuleList(DoubleConv(b + a, a) for a, b in zip(DECODER_WIDTHS[:-1], DECODER_WIDTHS[1:]))
        self.head = nn.Conv2d(DECODER_WIDTHS[0], num_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        size = x.shape[-2:]
        skips = [p(f) for p, f in zip(self.project, self.encoder(x))]
        y = skips[-1]
        for block, skip in zip(reversed(self.up), reversed(skips[:-1])):
            y = F.interpolate(y, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            y = block(torch.cat([y, skip], dim=1))
        return F.interpolate(self.head(y), size=size, mode="bilinear", align_corners=False)
