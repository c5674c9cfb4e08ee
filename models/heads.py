"""Task heads on panorama features: pixel classes, fuzzy pairwise preferences, place, doors.

Every head returns logits. Feature maps are panorama-shaped ``(B, C, h, w)`` with ``w`` along
azimuth (docs/CONVENTIONS.md), so:

* pixel heads (:class:`PixelHeads`) are ``1 x 1`` convolutions (one per output, dropout before
  them for MC-dropout), upsampled and warped back to the omni image by the network;
* the fuzzy pairwise head of an ``m``-class task is a pixel output with ``m (m - 1)`` channels,
  one independent logit ``r_ij`` per ordered pair in :func:`preference_pairs` order
  (:mod:`omnideep.fuzzy.preference` decomposes them);
* the place head (:class:`PlaceHead`) pools over the whole panorama (mean and max over
  elevation and azimuth), so its input is invariant to a roll of the columns, i.e. to the
  robot's heading;
* the door head (:class:`DoorHead`) pools each column over elevation and runs circular
  convolutions along azimuth: one door-presence logit and (closed, open) logits per column.
"""

from __future__ import annotations

import itertools

import torch
import torch.nn.functional as F
from omnideep.models.frontend import AzimuthPadded, upsample2x_azimuth
from torch import nn

__all__ = ["DoorHead", "PixelHeads", "PlaceHead", "preference_pairs"]


def preference_pairs(m: int) -> list[tuple[int, int]]:
    """Ordered class pairs ``(i, j)`` of the ``m (m - 1)`` preference logits, in channel order.

    ``itertools.permutations(range(m), 2)``: for ``m = 3`` ``(0, 1), (0, 2), (1, 0), (1, 2),
    (2, 0), (2, 1)``.
    """
    if m < 2:
        raise ValueError(f"a preference structure needs m >= 2 classes, got {m}")
    return list(itertools.permutations(range(m), 2))


class PixelHeads(nn.Module):
    """Per-pixel logits of several outputs from one feature map.

    Args:
        in_channels: channels ``C`` of the feature map.
        outputs: output name -> number of channels, in output order.
        dropout: channel dropout before the ``1 x 1`` classifiers (kept active for MC-dropout).

    Shapes:
        ``(B, C, h, w) -> {name: (B, outputs[name], h, w)}``.
    """

    def __init__(self, in_channels: int, outputs: dict[str, int], *, dropout: float = 0.1) -> None:
        super().__init__()
        if not outputs:
            raise ValueError("PixelHeads needs at least one output")
        self.outputs = dict(outputs)
        self.dropout = nn.Dropout2d(dropout)
        self.classifiers = nn.ModuleDict(
            {name: nn.Conv2d(in_channels, n, kernel_size=1) for name, n in self.outputs.items()}
        )

    def forward(self, features: torch.Tensor) -> dict[str, torch.Tensor]:
        x = self.dropout(features)
        return {name: head(x) for name, head in self.classifiers.items()}


class PlaceHead(nn.Module):
    """Place-category logits from a rotation-invariant pooling of features.

    Steps: (1) mean and max over all panorama cells (both invariant to a roll of the columns);
    (2) a two-layer MLP with dropout.

    Args:
        in_channels: channels ``C`` of the (deepest) feature map.
        num_classes: place categories (:data:`omnideep.classes.PLACE`).
        hidden: hidden units.
        dropout: dropout before the classifier.

    Shapes:
        ``(B, C, h, w) -> (B, num_classes)``.
    """

    def __init__(
        self, in_channels: int, num_classes: int, *, hidden: int = 64, dropout: float = 0.1
    ) -> None:
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(2 * in_channels, hidden),
            nn.ReLU(inplace=True),
            nn.Dropout(dropout),
            nn.Linear(hidden, num_classes),
        )

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        # Pools over the whole map (ONNX AveragePool / MaxPool: no Reduce* axes, which changed
        # at opset 18 and do not convert down to 17).
        size = tuple(features.shape[2:])
        pooled = torch.cat([F.avg_pool2d(features, size), F.max_pool2d(features, size)], dim=1)
        return self.mlp(pooled.flatten(1))


class DoorHead(nn.Module):
    """Per-azimuth door presence and state logits.

    Steps: (1) mean and max of each feature column over elevation -> ``(B, 2 C, 1, w)``;
    (2) two circular ``1 x 5`` convolutions along azimuth (a door spans several columns);
    (3) a ``1 x 1`` classifier to 1 presence + 2 state (closed, open) logits; (4) ``upsample``
    times a wrap-around ×2 upsampling to the panorama's columns.

    Args:
        in_channels: channels ``C`` of the feature map.
        hidden: channels of the azimuth convolutions.
        upsample: number of ×2 upsamplings from the feature map's columns to the panorama's.
        dropout: dropout before the classifier.

    Shapes:
        ``(B, C, h, w) -> presence (B, w 2^upsample), state (B, 2, w 2^upsample)``.
    """

    def __init__(
        self, in_channels: int, *, hidden: int = 32, upsample: int = 1, dropout: float = 0.1
    ) -> None:
        super().__init__()
        self.upsample = int(upsample)

        def conv(c_in: int) -> nn.Module:
            return AzimuthPadded(
                nn.Conv2d(c_in, hidden, kernel_size=(1, 5), padding=(0, 2), bias=False)
            )

        self.azimuth = nn.Sequential(
            conv(2 * in_channels),
            nn.BatchNorm2d(hidden),
            nn.ReLU(inplace=True),
            conv(hidden),
            nn.BatchNorm2d(hidden),
            nn.ReLU(inplace=True),
            nn.Dropout2d(dropout),
            nn.Conv2d(hidden, 3, kernel_size=1),
        )

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        rows = (features.shape[2], 1)
        columns = torch.cat([F.avg_pool2d(features, rows), F.max_pool2d(features, rows)], dim=1)
        logits = self.azimuth(columns)
        for _ in range(self.upsample):
            logits = upsample2x_azimuth(logits)
        logits = logits[:, :, 0, :]
        return logits[:, 0], logits[:, 1:3]
