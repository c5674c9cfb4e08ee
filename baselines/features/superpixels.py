"""Graph-based superpixels (Felzenszwalb and Huttenlocher 2004; thesis 4.4).

The thesis segments the omni image with sigma 0.5 and k ~ 100 (Fig. 4.3): superpixels keep the
image structure without fixing their number or size in advance. Pixels outside the mirror
annulus belong to no superpixel.
"""

from __future__ import annotations

import numpy as np

__all__ = ["felzenszwalb_superpixels", "relabel_consecutive", "superpixel_majority", "broadcast_regions"]


def relabel_consecutive(labels: np.ndarray) -> tuple[np.ndarray, int]:
    """Map the labels ``>= 0`` of ``labels`` to ``0 .. N-1`` (order of first value), -1 kept.

    Returns:
        ``(labels (H, W) int32, N)``.
    """
    out = np.full(labels.shape, -1, np.int32)
    inside = labels >= 0
    uniq, inverse = np.unique(labels[inside], return_inverse=True)
    out[inside] = inverse.astype(np.int32)
    return out, int(len(uniq))


def felzenszwalb_superpixels(
    rgb: np.ndarray,
    valid: np.ndarray | None = None,
    *,
    sigma: float = 0.5,
    k: float = 100.0,
    min_size: int = 20,
) -> tuple[np.ndarray, int]:
    """Superpixels of an omni image.

    Steps: (1) ``skimage.segmentation.felzenszwalb`` on the RGB image (``k`` is the scale on
    0..255 intensities, as in the original paper); (2) pixels outside ``valid`` get -1; (3)
    labels are made consecutive.

    Args:
        rgb: ``(H, W, 3)`` uint8 image.
        valid: ``(H, W)`` bool mirror annulus (default: every pixel).
        sigma: Gaussian pre-smoothing, pixels.
        k: the threshold function's constant (larger = larger superpixels).
        min_size: smallest superpixel, pixels (merged into a neighbour in post-processing).

    Returns:
        ``(labels (H, W) int32 in -1 .. N-1, N)``.
    """
    from skimage.segmentation import felzenszwalb

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H, W, 3), got shape {rgb.shape}")
    if valid is not None and valid.shape != rgb.shape[:2]:
        raise ValueError(f"valid must be {rgb.shape[:2]}, got {valid.shape}")
    labels = felzenszwalb(rgb, scale=float(k), sigma=float(sigma), min_size=int(min_size)).astype(np.int32)
    if valid is not None:
        labels[~np.asarray(valid, bool)] = -1
    return relabel_consecutive(labels)


def superpixel_majority(
    labels: np.ndarray, num: int, target: np.ndarray, num_classes: int, *, min_fraction: float = 0.3, ignore: int = 255
) -> tuple[np.ndarray, np.ndarray]:
    """The majority class of each superpixel among its labelled pixels (training targets).

    Args:
        labels: ``(H, W)`` superpixel ids, -1 outside.
        num: number of superpixels.
        target: ``(H, W)`` uint8 class ids, ``ignore`` where unlabelled.
        num_classes: classes ``0 .. num_classes-1``.
        min_fraction: superpixels with a smaller share of labelled pixels get ``ignore`` (sparse
            self-supervised labels cover parts of superpixels only).

    Returns:
        ``(num,)`` uint8 majority class (or ``ignore``) and ``(num,)`` float64 share of the
        superpixel's pixels that carry the majority class.
    """
    if target.shape != labels.shape:
        raise ValueError(f"target must be {labels.shape}, got {target.shape}")
    inside = labels >= 0
    lab = labels[inside].astype(np.int64)
    t = target[inside].astype(np.int64)
    size = np.bincount(lab, minlength=num).astype(np.float64)
    ok = t < num_classes
    counts = np.bincount(lab[ok] * num_classes + t[ok], minlength=num * num_classes).reshape(num, num_classes)
    labelled = counts.sum(axis=1)
    majority = counts.argmax(axis=1).astype(np.uint8)
    share = counts.max(axis=1) / np.maximum(size, 1.0)
    majority[labelled < min_fraction * np.maximum(size, 1.0)] = ignore
    majority[labelled == 0] = ignore
    return majority, share


def broadcast_regions(values: np.ndarray, labels: np.ndarray, fill: float = 0.0) -> np.ndarray:
    """Per-superpixel ``values (N, ...)`` painted back on the image: ``(H, W, ...)``, ``fill``
    outside every superpixel."""
    out = np.full(labels.shape + values.shape[1:], fill, values.dtype)
    inside = labels >= 0
    out[inside] = values[labels[inside]]
    return out
