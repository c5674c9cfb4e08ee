"""The panorama front end: omni image -> polar panorama inside the network, and back.

Every learned model sees the omni image through the same fixed warp
(:class:`omnideep.geometry.panorama.PolarPanoramaWarp`, bilinear ``grid_sample`` with
``align_corners=False``, the grid a buffer), so an exported model takes the raw omni image.
In the panorama a rotation of the robot about its vertical axis is a roll of the columns
(azimuth), so every convolution pads the columns circularly and the rows with zeros
(:func:`pad_azimuth`, :class:`AzimuthPadded`, :func:`circular_azimuth_padding_`) and every
upsampling wraps the columns (:func:`upsample2x_azimuth`): with panorama sizes divisible by the
backbone's stride, rolling the panorama by a multiple of that stride rolls every feature map.

Panorama axes are those of docs/CONVENTIONS.md: column ``j`` looks at azimuth
``pi - 2 pi (j + 0.5) / W_p``, row ``i`` at elevation decreasing from the top.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from omnideep.geometry.camera import CameraModel
from omnideep.geometry.panorama import PanoramaToOmniWarp, PolarPanoramaWarp
from omnideep.geometry.sampling import _sample, check_image

__all__ = [
    "StagedEncoder",
    "AzimuthPadded",
    "PanoramaFrontEnd",
    "circular_azimuth_padding_",
    "elevation_band",
    "pad_azimuth",
    "upsample2x_azimuth",
]


def elevation_band(camera: CameraModel) -> tuple[float, float]:
    """Elevation band ``(elevation_min, elevation_max)`` (radians) the camera's annulus sees.

    The same band as the contact sheet's panorama (:func:`omnideep.data.contact_sheet.elevation_band`):
    the rays at the blind spot's edge and at the mirror rim (clipped to the image).
    """
    from omnideep.data.contact_sheet import elevation_band as band

    return band(camera)


def pad_azimuth(x: torch.Tensor, left: int, right: int | None = None) -> torch.Tensor:
    """Circular padding of the last axis (panorama columns) of ``x (..., W)``.

    Written as a slice-and-concatenate so that it exports to ONNX as plain ``Slice``/``Concat``.

    Args:
        x: ``(..., W)`` tensor; ``left`` and ``right`` must not exceed ``W``.
        left, right: columns added on each side (``right`` defaults to ``left``).

    Returns:
        ``(..., W + left + right)``.
    """
    right = left if right is None else right
    width = x.shape[-1]
    if left < 0 or right < 0 or left > width or right > width:
        raise ValueError(f"circular padding ({left}, {right}) must lie in [0, W={width}]")
    parts = []
    if left:
        parts.append(x[..., width - left :])
    parts.append(x)
    if right:
        parts.append(x[..., :right])
    return torch.cat(parts, dim=-1) if len(parts) > 1 else x


class AzimuthPadded(nn.Module):
    """Wraps a Conv2d/MaxPool2d/AvgPool2d so that its column padding is circular.

    The wrapped layer keeps its row padding (zeros, or ``-inf`` for max pooling) and gets no
    column padding; :func:`pad_azimuth` adds it circularly first.

    Args:
        layer: an ``nn.Conv2d``, ``nn.MaxPool2d`` or ``nn.AvgPool2d`` with padding ``(ph, pw)``.
    """

    def __init__(self, layer: nn.Module) -> None:
        super().__init__()
        if not isinstance(layer, (nn.Conv2d, nn.MaxPool2d, nn.AvgPool2d)):
            raise TypeError(
                f"AzimuthPadded wraps Conv2d/MaxPool2d/AvgPool2d, got {type(layer).__name__}"
            )
        pad = layer.padding
        if isinstance(pad, str):
            raise ValueError(f"AzimuthPadded needs numeric padding, got padding={pad!r}")
        if isinstance(layer, nn.Conv2d) and layer.padding_mode != "zeros":
            raise ValueError(
                f"AzimuthPadded needs padding_mode='zeros', got {layer.padding_mode!r}"
            )
        ph, pw = (pad, pad) if isinstance(pad, int) else tuple(pad)
        self.pad_columns = int(pw)
        layer.padding = (int(ph), 0)
        self.layer = layer

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layer(pad_azimuth(x, self.pad_columns))

    def extra_repr(self) -> str:
        return f"pad_columns={self.pad_columns}"


def circular_azimuth_padding_(module: nn.Module) -> nn.Module:
    """Make every padded conv/pool layer inside ``module`` pad the columns circularly, in place.

    Walks the module tree and wraps each ``Conv2d``/``MaxPool2d``/``AvgPool2d`` with a non-zero
    column padding in :class:`AzimuthPadded` (used on the torchvision backbones, whose layers pad
    with zeros). Returns ``module``.
    """
    for name, child in list(module.named_children()):
        if isinstance(child, AzimuthPadded):
            continue
        if isinstance(child, (nn.Conv2d, nn.MaxPool2d, nn.AvgPool2d)):
            pad = child.padding
            pw = pad if isinstance(pad, int) else (pad[1] if not isinstance(pad, str) else None)
            if pw is None:
                raise ValueError(f"{name}: circular padding needs numeric padding, got {pad!r}")
            if pw:
                setattr(module, name, AzimuthPadded(child))
        else:
            circular_azimuth_padding_(child)
    return module


def upsample2x_azimuth(x: torch.Tensor) -> torch.Tensor:
    """Bilinear ×2 upsampling of ``(B, C, H, W)`` whose columns wrap (``align_corners=False``).

    One column of circular padding each side, a ×2 bilinear upsampling, then two columns cropped
    each side: output column ``j`` samples input column ``(j + 0.5) / 2 - 0.5`` interpolating
    across the panorama's seam instead of clamping at it. Returns ``(B, C, 2 H, 2 W)``.
    """
    width = x.shape[-1]
    up = F.interpolate(pad_azimuth(x, 1), scale_factor=2.0, mode="bilinear", align_corners=False)
    return up[..., 2 : 2 + 2 * width]


class StagedEncoder(nn.Module):
    """An encoder run stage by stage: subclasses set ``self.stages`` (an ``nn.ModuleList``)
    and ``self.channels``; :meth:`forward` returns every stage's output (strides 2 to 32)."""

    stages: nn.ModuleList

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        out = []
        for stage in self.stages:
            x = stage(x)
            out.append(x)
        return out


class PanoramaFrontEnd(nn.Module):
    """The fixed warps between a camera's omni image and its polar panorama.

    Args:
        camera: the omni camera; inputs are ``(B, C, camera.height, camera.width)``.
        height, width: panorama size ``(H_p, W_p)`` (rows over the elevation band, columns over
            the full turn of azimuth).
        elevation_min, elevation_max: elevation band in radians; default: the band the camera's
            annulus sees (:func:`elevation_band`).
        output_stride: the maps warped back to the omni image are ``(H_p / s, W_p / s)``
            panoramas over the same band (the heads' resolution): the back warp's bilinear
            sampling is the upsampling, so no ×s resize of many channels runs first.

    Attributes:
        to_panorama: :class:`~omnideep.geometry.panorama.PolarPanoramaWarp`.
        to_omni: :class:`~omnideep.geometry.panorama.PanoramaToOmniWarp` from
            ``(H_p / s, W_p / s)``.
    """

    def __init__(
        self,
        camera: CameraModel,
        *,
        height: int,
        width: int,
        elevation_min: float | None = None,
        elevation_max: float | None = None,
        output_stride: int = 1,
    ) -> None:
        super().__init__()
        if height % output_stride or width % output_stride:
            raise ValueError(
                f"panorama size ({height}, {width}) must be a multiple of output_stride={output_stride}"
            )
        if elevation_min is None or elevation_max is None:
            e_min, e_max = elevation_band(camera)
            elevation_min = e_min if elevation_min is None else elevation_min
            elevation_max = e_max if elevation_max is None else elevation_max
        self.panorama_size = (int(height), int(width))
        self.omni_size = (int(camera.height), int(camera.width))
        self.elevation_band = (float(elevation_min), float(elevation_max))
        band = {"elevation_min": self.elevation_band[0], "elevation_max": self.elevation_band[1]}
        self.to_panorama = PolarPanoramaWarp(camera, height=height, width=width, **band)
        self.output_stride = int(output_stride)
        self.to_omni = PanoramaToOmniWarp(
            camera, height=height // output_stride, width=width // output_stride, **band
        )

    @property
    def azimuth_per_column(self) -> float:
        """Azimuth step between panorama columns, radians."""
        return 2.0 * math.pi / self.panorama_size[1]

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """Omni image ``(B, C, H, W)`` -> panorama ``(B, C, H_p, W_p)``."""
        return self.to_panorama(image)

    def omni(self, maps: torch.Tensor) -> torch.Tensor:
        """Panorama maps ``(B, C, H_p / s, W_p / s)`` -> omni image ``(B, C, H, W)``, bilinear.

        The same sampling as :attr:`to_omni` without its final multiplication by the valid mask:
        the warp's grid points outside the input wherever the mask is false, so ``grid_sample``'s
        zero padding already gives 0 there (one full-size multiply less at inference).
        """
        check_image(maps, "panorama maps", size=self.to_omni.input_size)
        return _sample(maps, self.to_omni.grid.to(maps.dtype), None, wrap_columns=True)

    def extra_repr(self) -> str:
        e0, e1 = (math.degrees(e) for e in self.elevation_band)
        return f"omni={self.omni_size}, panorama={self.panorama_size}, elevation_deg=({e0:.1f}, {e1:.1f})"
