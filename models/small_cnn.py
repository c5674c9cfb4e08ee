"""The purpose-built small encoder-decoder for panoramas (~0.1 M parameters at ``width=16``).

Encoder (:class:`SmallEncoder`): a ``3 x 3`` stride-2 stem and three stride-2 stages of
depthwise-separable convolutions (:class:`DSConv`: depthwise ``3 x 3``, BatchNorm, ReLU,
pointwise ``1 x 1``, BatchNorm, ReLU; residual where shapes allow), channels
``(w, 2 w, 4 w, 8 w)`` at strides ``(2, 4, 8, 16)``, the last stage with a dilated block for
context along azimuth. Decoder (:class:`LightDecoder`, shared with the torchvision backbones):
a top-down path of ``1 x 1`` laterals, wrap-around ×2 upsamplings and one depthwise-separable
smoothing per level, ending at stride 2. Every padded layer pads the columns (azimuth)
circularly (:func:`omnideep.models.frontend.circular_azimuth_padding_`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import torch
from omnideep.models.frontend import circular_azimuth_padding_, upsample2x_azimuth
from torch import nn

from omnideep.geometry.camera import CameraModel

if TYPE_CHECKING:
    from omnideep.models.perception import PerceptionNet

__all__ = ["DSConv", "LightDecoder", "SmallEncoder", "small_perception_net"]


class DSConv(nn.Module):
    """Depthwise-separable ``3 x 3`` convolution block, residual when ``stride == 1`` and ``c_in == c_out``.

    Args:
        c_in, c_out: input and output channels.
        stride: 1 or 2.
        dilation: of the depthwise convolution.

    Shapes:
        ``(B, c_in, h, w) -> (B, c_out, h / stride, w / stride)``.
    """

    def __init__(self, c_in: int, c_out: int, *, stride: int = 1, dilation: int = 1) -> None:
        super().__init__()
        self.residual = stride == 1 and c_in == c_out
        self.block = nn.Sequential(
            nn.Conv2d(
                c_in,
                c_in,
                3,
                stride=stride,
                padding=dilation,
                dilation=dilation,
                groups=c_in,
                bias=False,
            ),
            nn.BatchNorm2d(c_in),
            nn.ReLU(inplace=True),
            nn.Conv2d(c_in, c_out, 1, bias=False),
            nn.BatchNorm2d(c_out),
        )
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.block(x)
        return self.act(y + x if self.residual else y)


class SmallEncoder(nn.Module):
    """Four feature maps at strides 2, 4, 8, 16 of a ``(B, 3, H_p, W_p)`` panorama.

    Args:
        width: channels of the stem; stages have ``(w, 2 w, 4 w, 8 w)``.

    Attributes:
        channels: channels of each returned feature map (stride 2, 4, 8, 16).
    """

    def __init__(self, *, width: int = 16) -> None:
        super().__init__()
        if width < 4:
            raise ValueError(f"width must be >= 4, got {width}")
        w = int(width)
        self.channels = (w, 2 * w, 4 * w, 8 * w)
        self.stages = nn.ModuleList(
            [
                nn.Sequential(
                    nn.Conv2d(3, w, 3, stride=2, padding=1, bias=False),
                    nn.BatchNorm2d(w),
                    nn.ReLU(inplace=True),
                ),
                nn.Sequential(DSConv(w, 2 * w, stride=2), DSConv(2 * w, 2 * w)),
                nn.Sequential(DSConv(2 * w, 4 * w, stride=2), DSConv(4 * w, 4 * w)),
                nn.Sequential(
                    DSConv(4 * w, 8 * w, stride=2),
                    DSConv(8 * w, 8 * w),
                    DSConv(8 * w, 8 * w, dilation=2),
                ),
            ]
        )
        circular_azimuth_padding_(self)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        features = []
        for stage in self.stages:
            x = stage(x)
            features.append(x)
        return features


class LightDecoder(nn.Module):
    """Top-down decoder: deepest features upsampled ×2 per level, added to ``1 x 1`` laterals.

    Steps per level, deepest first: ``y = smooth(lateral(f_k) + up2(y))`` with ``up2`` the
    wrap-around bilinear upsampling (:func:`~omnideep.models.frontend.upsample2x_azimuth`).

    Args:
        channels: channels of the encoder's feature maps, shallowest (stride 2) first; each is
            assumed twice the resolution of the next.
        out_channels: channels of the decoded map.

    Shapes:
        ``[(B, channels[k], H / 2^(k+1), W / 2^(k+1))] -> (B, out_channels, H / 2, W / 2)``.
    """

    def __init__(self, channels: Sequence[int], out_channels: int) -> None:
        super().__init__()
        self.laterals = nn.ModuleList(
            [
                nn.Sequential(
                    nn.Conv2d(c, out_channels, 1, bias=False), nn.BatchNorm2d(out_channels)
                )
                for c in channels
            ]
        )
        self.smooth = nn.ModuleList([DSConv(out_channels, out_channels) for _ in channels[:-1]])
        circular_azimuth_padding_(self)

    def forward(self, features: Sequence[torch.Tensor]) -> torch.Tensor:
        if len(features) != len(self.laterals):
            raise ValueError(
                f"LightDecoder expects {len(self.laterals)} feature maps, got {len(features)}"
            )
        y = self.laterals[-1](features[-1])
        for k in range(len(features) - 2, -1, -1):
            y = self.smooth[k](self.laterals[k](features[k]) + upsample2x_azimuth(y))
        return y


def small_perception_net(
    *,
    camera: CameraModel,
    tasks: Sequence[str] | None = None,
    width: int = 16,
    panorama_size: tuple[int, int] = (64, 256),
    fuzzy: bool = True,
    dropout: float = 0.1,
) -> PerceptionNet:
    """The small CNN perception network for ``camera`` (see :class:`~omnideep.models.perception.PerceptionNet`)."""
    from omnideep.models.perception import build_perception_net

    return build_perception_net(
        "small", camera=camera, tasks=tasks, width=width, panorama_size=panorama_size, fuzzy=fuzzy, dropout=dropout
    )
