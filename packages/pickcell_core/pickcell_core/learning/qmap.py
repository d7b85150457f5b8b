"""The Q-map network: Transporter's ResNet43-8s, an H x W RGB image -> H x W values.

As ravens builds it: a 3x3 stem, then eight stages of two bottleneck residual blocks
(1x1, 3x3, 1x1; the first block of a stage has a 1x1 projection on its shortcut): three
stride-2 stages in the encoder (/8), three bilinear x2 upsamplings in the decoder, one
output channel. ReLU after every layer but the last stage's block outputs, so the output
is an unbounded value per pixel: a Q value (DQL) or a logit (BC). ``width`` scales every
channel count; 1.0 is the paper's network (9.83 M parameters at 3 input channels), 0.25
(0.62 M) suits small CPU runs.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

# (channels, stride, upsample before) of the stages before the one-channel head stage.
STAGES = ((64, 1, False), (128, 2, False), (256, 2, False), (512, 2, False), (256, 1, False), (128, 1, True), (64, 1, True))
HEAD_CHANNELS = 16
STEM_CHANNELS = 64
DOWNSAMPLE = 8  # the image side must be a multiple of this
MIN_WIDTH, MAX_WIDTH = 0.15, 4.0  # the widths a trainer builds (narrower crashes oneDNN)


def scaled(channels: int, width: float) -> int:
    """Channels at a width multiplier (at least 4)."""
    return max(4, round(channels * width))


class Bottleneck(nn.Module):
    """1x1 -> 3x3 -> 1x1 with a residual shortcut (projected when shape changes)."""

    def __init__(self, in_ch: int, ch: int, out_ch: int, stride: int = 1, project: bool = False, activation: bool = True):
        super().__init__()
        self.conv1 = nn.Conv2d(in_ch, ch, 1, stride=stride)
        self.conv2 = nn.Conv2d(ch, ch, 3, padding=1)
        self.conv3 = nn.Conv2d(ch, out_ch, 1)
        self.shortcut = nn.Conv2d(in_ch, out_ch, 1, stride=stride) if project else None
        self.activation = activation

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv3(F.relu(self.conv2(F.relu(self.conv1(x)))))
        y = y + (self.shortcut(x) if self.shortcut is not None else x)
        return F.relu(y) if self.activation else y


def block_plan(width: float) -> list[tuple[int, int, int, int, bool, bool, bool]]:
    """The network's bottleneck blocks at ``width``, in order: (in channels, channels, out
    channels, stride, projected shortcut, activation, upsample before)."""
    plan, ch_in = [], scaled(STEM_CHANNELS, width)
    for channels, stride, upsample in STAGES:
        ch = scaled(channels, width)
        plan += [(ch_in, ch, ch, stride, True, True, upsample), (ch, ch, ch, 1, False, True, False)]
        ch_in = ch
    head = scaled(HEAD_CHANNELS, width)
    return [*plan, (ch_in, head, 1, 1, True, False, True), (1, head, 1, 1, False, False, False)]


class QMapNet(nn.Module):
    """ResNet43-8s: (B, 3, H, W) float images in [0, 1] -> (B, H, W) per-pixel values."""

    def __init__(self, width: float = 1.0, in_channels: int = 3):
        super().__init__()
        if not 0.0 < width <= 4.0:
            raise ValueError(f"width must be in (0, 4], got {width}")
        self.width, self.in_channels = float(width), in_channels
        self.stem = nn.Conv2d(in_channels, scaled(STEM_CHANNELS, width), 3, padding=1)
        plan = block_plan(width)
        self.upsample_before = [b[6] for b in plan]
        self.blocks = nn.ModuleList(Bottleneck(i, c, o, stride, project=p, activation=a) for i, c, o, stride, p, a, _ in plan)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if images.ndim != 4 or images.shape[1] != self.in_channels:
            raise ValueError(f"expected images of shape (B, {self.in_channels}, H, W), got {tuple(images.shape)}")
        if images.shape[2] % DOWNSAMPLE or images.shape[3] % DOWNSAMPLE:
            raise ValueError(f"image sides must be multiples of {DOWNSAMPLE}, got {tuple(images.shape[2:])}")
        x = F.relu(self.stem(images))
        for block, upsample in zip(self.blocks, self.upsample_before, strict=True):
            if upsample:
                x = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
            x = block(x)
        return x[:, 0]

    def shape(self) -> dict:
        """What a checkpoint must match to load into this network."""
        return {"network": "resnet43_8s", "width": self.width, "in_channels": self.in_channels}


def tensor_shapes(width: float, in_channels: int = 3) -> dict[str, tuple[int, ...]]:
    """The shapes of a QMapNet's state-dict tensors at ``width``, from its block plan: no
    network is built, no memory allocated."""
    stem = scaled(STEM_CHANNELS, width)
    shapes = {"stem.weight": (stem, in_channels, 3, 3), "stem.bias": (stem,)}
    for b, (ch_in, ch, ch_out, _, project, _, _) in enumerate(block_plan(width)):
        convs = {"conv1": (ch, ch_in, 1), "conv2": (ch, ch, 3), "conv3": (ch_out, ch, 1)} | (
            {"shortcut": (ch_out, ch_in, 1)} if project else {}
        )
        for name, (out, inp, k) in convs.items():
            shapes |= {f"blocks.{b}.{name}.weight": (out, inp, k, k), f"blocks.{b}.{name}.bias": (out,)}
    return shapes


def to_input(rgb_u8: torch.Tensor) -> torch.Tensor:
    """(B, H, W, 3) uint8 images -> (B, 3, H, W) float in [0, 1]."""
    return rgb_u8.permute(0, 3, 1, 2).float().div_(255.0)
