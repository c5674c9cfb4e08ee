"""ResNet-18 (torchvision, ``weights=None``) as a panorama encoder, for comparison.

Stages at strides 2 (stem), 4 (max pool + ``layer1``), 8, 16, 32 (``layer2..4``), channels
64, 64, 128, 256, 512; every padded layer pads the columns circularly. Trains from scratch.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from omnideep.models.frontend import StagedEncoder, circular_azimuth_padding_
from torch import nn

from omnideep.geometry.camera import CameraModel

if TYPE_CHECKING:
    from omnideep.models.perception import PerceptionNet

__all__ = ["ResNet18Encoder", "resnet18_perception_net"]


class ResNet18Encoder(StagedEncoder):
    """Feature maps at strides 2, 4, 8, 16, 32 of a ``(B, 3, H_p, W_p)`` panorama.

    Attributes:
        channels: ``(64, 64, 128, 256, 512)``.
    """

    def __init__(self) -> None:
        super().__init__()
        from torchvision.models import resnet18

        r = resnet18(weights=None)
        self.stages = nn.ModuleList(
            [
                nn.Sequential(r.conv1, r.bn1, r.relu),
                nn.Sequential(r.maxpool, r.layer1),
                r.layer2,
                r.layer3,
                r.layer4,
            ]
        )
        self.channels = (64, 64, 128, 256, 512)
        circular_azimuth_padding_(self)


def resnet18_perception_net(
    *,
    camera: CameraModel,
    tasks: Sequence[str] | None = None,
    width: int = 64,
    panorama_size: tuple[int, int] = (64, 256),
    fuzzy: bool = True,
    dropout: float = 0.1,
) -> PerceptionNet:
    """ResNet-18 perception network; ``width`` is the decoder's channels."""
    from omnideep.models.perception import build_perception_net

    return build_perception_net(
        "resnet18", camera=camera, tasks=tasks, width=width, panorama_size=panorama_size, fuzzy=fuzzy, dropout=dropout
    )
