"""A U-Net sized for a companion computer.

Two stride-2 3×3 conv-BN-ReLU layers first bring the input to quarter resolution, where the
encoder-decoder works; bilinear upsampling brings the logits back. On 2 CPU threads at 288×512
that stem makes the network about 3.5× faster than a plain U-Net of the same widths, and
depthwise blocks were measured no faster on this CPU while training about 3× slower.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from riskland.perception.model_meta import DEFAULT_WIDTHS


def _conv(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))


class DoubleConv(nn.Sequential):
    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__(_conv(c_in, c_out), _conv(c_out, c_out))


# Five levels give the context that tells a flat roof from a road; the fifth costs little at 1/64 scale.


class UNet(nn.Module):
    """Logits for `num_classes` at the input's resolution; any input size divisible by 32."""

    def __init__(self, num_classes: int, widths: tuple[int, ...] = DEFAULT_WIDTHS, in_channels: int = 3) -> None:
        super().__init__()
        self.num_classes = num_classes
        self.widths = tuple(widths)
        self.stem = nn.Sequential(_conv(in_channels, widths[0], 2), _conv(widths[0], widths[0], 2))
        self.down = nn.ModuleList([DoubleConv(widths[0], widths[0])] + [DoubleConv(a, b) for a, b in zip(widths[:-1], widths[1:])])
        self.up = nn.ModuleList([DoubleConv(b + a, a) for a, b in zip(widths[:-1], widths[1:])])
        self.head = nn.Conv2d(widths[0], num_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        size = x.shape[-2:]
        y = self.stem(x)
        skips = []
        for i, block in enumerate(self.down):
            if i:
                y = F.max_pool2d(y, 2)
            y = block(y)
            skips.append(y)
        for block, skip in zip(reversed(self.up), reversed(skips[:-1])):
            y = F.interpolate(y, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            y = block(torch.cat([y, skip], dim=1))
        return F.interpolate(self.head(y), size=size, mode="bilinear", align_corners=False)
