"""MobileNetV3-small (torchvision, ``weights=None``) as a panorama encoder, for comparison.

The torchvision ``features`` are cut into five stages at strides 2, 4, 8, 16, 32 (channels
16, 16, 24, 48, 96; the final ``1 x 1`` expansion to 576 channels is dropped) and every padded
layer is made to pad the columns circularly. The squeeze-excitation blocks' adaptive average
pools become :class:`WholeMapAvgPool` (ONNX ``AveragePool`` instead of ``ReduceMean``, whose
axes input of opset 18 does not convert down to opset 17). No weights are downloaded: the
network trains from scratch.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F
from omnideep.models.frontend import StagedEncoder, circular_azimuth_padding_
from torch import nn

from omnideep.geometry.camera import CameraModel

if TYPE_CHECKING:
    from omnideep.models.perception import PerceptionNet

__all__ = ["MobileNetV3SmallEncoder", "WholeMapAvgPool", "mobilenet_v3_small_perception_net"]

#: torchvision ``mobilenet_v3_small().features`` index ranges of the stride-2..32 stages.
_STAGES = ((0, 1), (1, 2), (2, 4), (4, 9), (9, 12))


class WholeMapAvgPool(nn.Module):
    """Average over all cells, ``(B, C, h, w) -> (B, C, 1, 1)``, as one ``avg_pool2d`` of kernel ``(h, w)``."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.avg_pool2d(x, tuple(x.shape[2:]))


class MobileNetV3SmallEncoder(StagedEncoder):
    """Feature maps at strides 2, 4, 8, 16, 32 of a ``(B, 3, H_p, W_p)`` panorama.

    Attributes:
        channels: ``(16, 16, 24, 48, 96)``.
    """

    def __init__(self) -> None:
        super().__init__()
        from torchvision.models import mobilenet_v3_small
        from torchvision.ops.misc import SqueezeExcitation

        features = mobilenet_v3_small(weights=None).features
        for module in features.modules():
            if isinstance(module, SqueezeExcitation):
                module.avgpool = WholeMapAvgPool()
        self.stages = nn.ModuleList([nn.Sequential(*features[a:b]) for a, b in _STAGES])
        self.channels = (16, 16, 24, 48, 96)
        circular_azimuth_padding_(self)


def mobilenet_v3_small_perception_net(
    *,
    camera: CameraModel,
    tasks: Sequence[str] | None = None,
    width: int = 32,
    panorama_size: tuple[int, int] = (64, 256),
    fuzzy: bool = True,
    dropout: float = 0.1,
) -> PerceptionNet:
    """MobileNetV3-small perception network; ``width`` is the decoder's channels."""
    from omnideep.models.perception import build_perception_net

    return build_perception_net(
        "mobilenet_v3_small", camera=camera, tasks=tasks, width=width, panorama_size=panorama_size, fuzzy=fuzzy, dropout=dropout
    )
