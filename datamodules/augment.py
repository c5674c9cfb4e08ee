"""Batch augmentations for omni training batches (kornia).

Rotation invariance is a property of the sensor: turning the robot about its vertical axis
rotates the omni image about the mirror centre (docs/CONVENTIONS.md: azimuth grows
counter-clockwise on screen). :func:`rotate_batch` applies that to a whole batch of the
datamodule's dicts — the image (bilinear), every pixel label (nearest), the valid mask and the
per-azimuth door targets (a roll of the bins) by the *same* angle, so the targets stay exact:

* angles are whole multiples of one door bin, ``2 pi / A``; rotating the image by ``+k`` bins
  (counter-clockwise on screen) shows what the robot would see after turning by ``-k`` bins, and
  door bin ``a`` then holds what bin ``a + k`` held (``roll(door, -k)``);
* layout classes live in the robot's Manhattan frame: a quarter turn swaps plane-x and plane-y,
  a half turn keeps them; away from quarter turns the axis of a wall is unknown, so plane-x/y
  pixels become ``IGNORE`` when the angle is more than ``layout_tolerance`` from a quarter turn
  (plane-z, horizontal, is kept at any angle).

Photometric jitter (:class:`OmniAugment`): colour and exposure (kornia ``ColorJitter``,
``RandomGamma``), blur (``RandomGaussianBlur``) and sensor noise (``RandomGaussianNoise``), on the
image only. Randomness comes from torch's global generator (``seed_everything`` fixes it).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from omnideep.classes import IGNORE, LAYOUT

__all__ = ["OmniAugment", "rotate_batch", "rotate_layout", "PIXEL_LABELS"]

#: Batch keys holding ``(B, H, W)`` pixel labels (int64 with IGNORE), rotated with nearest.
PIXEL_LABELS = ("semantic", "freespace", "layout")
_PLANE_X, _PLANE_Y = LAYOUT.index("plane-x"), LAYOUT.index("plane-y")


def _rotate(x: torch.Tensor, degrees: torch.Tensor, center: torch.Tensor, mode: str) -> torch.Tensor:
    from kornia.geometry.transform import rotate

    # kornia normalises pixel coordinates with align_corners=True, which is exact for centre-
    # of-pixel coordinates (see omnideep.geometry.sampling); positive = counter-clockwise.
    return rotate(x, degrees, center=center, mode=mode, padding_mode="zeros", align_corners=True)


def rotate_layout(layout: torch.Tensor, bins: torch.Tensor, num_bins: int, tolerance: float) -> torch.Tensor:
    """Layout labels ``(B, H, W)`` after turning each image by ``bins[b]`` door bins.

    Odd quarter turns swap plane-x and plane-y; plane-x/y pixels of an image turned farther
    than ``tolerance`` (radians) from a quarter turn become ``IGNORE``.
    """
    angle = bins.to(torch.float64) * (2.0 * math.pi / num_bins)
    quarters = torch.round(angle / (math.pi / 2))
    residual = (angle - quarters * (math.pi / 2)).abs()
    odd = (quarters.remainder(2) == 1).view(-1, 1, 1)
    unsure = (residual > tolerance + 1e-9).view(-1, 1, 1)
    is_x, is_y = layout == _PLANE_X, layout == _PLANE_Y
    out = layout.clone()
    out[odd & is_x] = _PLANE_Y
    out[odd & is_y] = _PLANE_X
    out[unsure & (is_x | is_y)] = IGNORE
    return out


def rotate_batch(
    batch: dict[str, torch.Tensor],
    bins: torch.Tensor,
    *,
    center: tuple[float, float],
    layout_tolerance: float = math.radians(10.0),
) -> dict[str, torch.Tensor]:
    """Turn every sample of a batch about the mirror centre by a whole number of door bins.

    Args:
        batch: the datamodule's dict: ``image (B, 3, H, W)`` float; optional ``valid (B, H, W)``
            bool, ``semantic``/``freespace``/``layout`` ``(B, H, W)`` int64 with IGNORE,
            ``confidence (B, H, W)`` float, ``door (B, A)``, ``door_state (B, A)``; other keys
            (``place``, ...) are rotation invariant and passed through.
        bins: ``(B,)`` integer turn of each sample in door bins (``2 pi / A`` radians each),
            positive counter-clockwise on screen.
        center: mirror centre ``(cx, cy)`` in pixels.
        layout_tolerance: radians; see :func:`rotate_layout`.

    Returns:
        A new dict with the same keys; pixels rotated in from outside the image are 0 in the
        image, False in ``valid``, IGNORE in labels and 0 in ``confidence``.
    """
    image = batch["image"]
    if image.ndim != 4:
        raise ValueError(f"batch['image'] must be (B, 3, H, W), got {tuple(image.shape)}")
    b = image.shape[0]
    bins = torch.as_tensor(bins, device=image.device).long().view(-1)
    if bins.shape != (b,):
        raise ValueError(f"bins must be ({b},) for a batch of {b}, got {tuple(bins.shape)}")
    if "door" in batch:
        num_bins = batch["door"].shape[-1]
    else:
        raise ValueError("rotate_batch needs batch['door'] (B, A): the angle unit is one door bin")
    degrees = bins.to(image.dtype) * (360.0 / num_bins)
    c = torch.tensor([center], dtype=image.dtype, device=image.device).expand(b, 2)
    out = dict(batch)
    out["image"] = _rotate(image, degrees, c, "bilinear")
    # Every nearest-sampled map in one call: valid, confidence, labels (ids shifted by one so
    # that zero padding reads as "outside" -> IGNORE).
    nearest = [k for k in ("valid", "confidence", *PIXEL_LABELS) if k in batch]
    if nearest:
        stack = torch.stack(
            [batch[k].to(image.dtype) + (1.0 if k in PIXEL_LABELS else 0.0) for k in nearest], dim=1
        )
        moved = _rotate(stack, degrees, c, "nearest")
        for channel, key in enumerate(nearest):
            value = moved[:, channel]
            if key == "valid":
                out[key] = value > 0.5
            elif key == "confidence":
                out[key] = value
            else:
                label = torch.round(value).long() - 1
                label[label < 0] = IGNORE
                out[key] = label
    if "layout" in out:
        out["layout"] = rotate_layout(out["layout"], bins, num_bins, layout_tolerance)
    for key in ("door", "door_state"):
        if key in batch:
            out[key] = torch.stack([torch.roll(batch[key][i], -int(bins[i]), dims=-1) for i in range(b)])
    return out


class OmniAugment(nn.Module):
    """Random azimuth turn plus photometric jitter of a training batch (see the module docstring).

    Args:
        center: mirror centre ``(cx, cy)``, pixels.
        rotate: draw a uniform turn (whole door bins) per sample.
        brightness, contrast, saturation, hue: ``ColorJitter`` strengths (applied with p=0.8);
            hue is off by default: it costs 4x the rest of the jitter (HSV round trip) and the
            renderer already varies white balance.
        gamma: exposure range of ``RandomGamma`` (p=0.5).
        blur_sigma: ``RandomGaussianBlur`` sigma range, pixels (5x5 kernel, p=0.3).
        noise_std: ``RandomGaussianNoise`` std in [0, 1] image units (p=0.5).
        layout_tolerance: radians; see :func:`rotate_layout`.
    """

    def __init__(
        self,
        center: tuple[float, float],
        *,
        rotate: bool = True,
        brightness: float = 0.3,
        contrast: float = 0.3,
        saturation: float = 0.3,
        hue: float = 0.0,
        gamma: tuple[float, float] = (0.7, 1.4),
        blur_sigma: tuple[float, float] = (0.1, 1.2),
        noise_std: float = 0.02,
        layout_tolerance: float = math.radians(10.0),
    ) -> None:
        super().__init__()
        import kornia.augmentation as K

        self.center = (float(center[0]), float(center[1]))
        self.rotate = rotate
        self.layout_tolerance = layout_tolerance
        self.photometric = nn.Sequential(
            K.ColorJitter(brightness, contrast, saturation, hue, p=0.8),
            K.RandomGamma(gamma, p=0.5),
            K.RandomGaussianBlur((5, 5), blur_sigma, p=0.3),
            K.RandomGaussianNoise(std=noise_std, p=0.5),
        )

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Augmented copy of ``batch`` (image stays float in [0, 1])."""
        out = dict(batch)
        if self.rotate:
            b, num_bins = batch["image"].shape[0], batch["door"].shape[-1]
            bins = torch.randint(0, num_bins, (b,), device=batch["image"].device)
            out = rotate_batch(out, bins, center=self.center, layout_tolerance=self.layout_tolerance)
        image = self.photometric(out["image"])
        out["image"] = image.clamp(0.0, 1.0)
        return out
