"""Training augmentation of the place protocol (thesis 6.7): rotations about the mirror centre
and mirror flips of the omni image (with its annulus mask)."""

from __future__ import annotations

import numpy as np

__all__ = ["rotate_omni", "augment_omni", "AUGMENT_ANGLES_DEG"]

#: Rotations (degrees) added to each training image besides the original and two flips.
AUGMENT_ANGLES_DEG = (45.0, 90.0, 135.0)


def rotate_omni(image: np.ndarray, angle_deg: float, centre: tuple[float, float]) -> np.ndarray:
    """``image`` (``(H, W)`` or ``(H, W, C)``) rotated by ``angle_deg`` about pixel ``centre``
    ``(cx, cy)``; nearest neighbour for masks (bool), bilinear otherwise; zeros outside."""
    import cv2

    is_mask = image.dtype == bool
    src = image.astype(np.uint8) if is_mask else np.ascontiguousarray(image)
    m = cv2.getRotationMatrix2D((float(centre[0]), float(centre[1])), float(angle_deg), 1.0)
    out = cv2.warpAffine(
        src, m, (image.shape[1], image.shape[0]),
        flags=cv2.INTER_NEAREST if is_mask else cv2.INTER_LINEAR, borderValue=0,
    )
    return out.astype(bool) if is_mask else out


def augment_omni(
    rgb: np.ndarray, valid: np.ndarray, centre: tuple[float, float], angles_deg: tuple[float, ...] = AUGMENT_ANGLES_DEG
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The original, its rotations by ``angles_deg`` and its horizontal and vertical flips:
    ``len(angles_deg) + 3`` ``(rgb, valid)`` pairs (6 with the defaults, as in 6.7)."""
    out = [(rgb, valid)]
    out += [(rotate_omni(rgb, a, centre), rotate_omni(valid, a, centre) & valid) for a in angles_deg]
    out += [(np.ascontiguousarray(rgb[:, ::-1]), np.ascontiguousarray(valid[:, ::-1])),
            (np.ascontiguousarray(rgb[::-1]), np.ascontiguousarray(valid[::-1]))]
    return out
