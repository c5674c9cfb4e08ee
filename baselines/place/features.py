"""Whole-image place features (thesis 6.4) with one fit/transform interface.

:class:`PlaceFeature` turns an omni image and its annulus mask into one vector. Global
descriptors (GIST, LBP-riu, LBP-HF, colour histograms) need no fitting; bag-of-words features
(HOG 2x2 / 3x3 blocks, dense SIFT, PHOW in grey, RGB or HSV, self-similarity) learn a k-means vocabulary on the
training images first.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from omnideep.baselines.features.bow import BagOfWords
from omnideep.baselines.features.colour import colour_histogram
from omnideep.baselines.features.gist import gabor_bank, gist
from omnideep.baselines.features.gradient import dense_sift, hog_blocks, hog_cells, phow
from omnideep.baselines.features.ssim import self_similarity
from omnideep.baselines.features.texture import lbp_hf_histogram, lbp_riu_histogram

__all__ = ["PLACE_FEATURES", "PlaceFeature", "to_gray"]

_GLOBAL = ("gist", "lbp_riu", "lbp_hf", "colour_rgb", "colour_hsv", "colour_lab")
_BOW = ("hog2x2_bow", "hog3x3_bow", "dsift_bow", "phow_gray_bow", "phow_rgb_bow", "phow_hsv_bow", "ssim_bow")
#: The feature names accepted by :class:`PlaceFeature`.
PLACE_FEATURES = _GLOBAL + _BOW
_HOG_CELL = 8  # pixels per HOG cell


def to_gray(rgb: np.ndarray) -> np.ndarray:
    """``(H, W)`` uint8 grey of an ``(H, W, 3)`` uint8 RGB image."""
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(rgb, np.uint8), cv2.COLOR_RGB2GRAY)


class PlaceFeature:
    """One of :data:`PLACE_FEATURES` for whole omni images.

    Args:
        name: feature name.
        num_words: vocabulary size of the bag-of-words features.
        pyramid: spatial-pyramid levels of the bag of words (1 = none).
        seed: vocabulary seed.
    """

    def __init__(self, name: str, *, num_words: int = 200, pyramid: int = 1, seed: int = 0) -> None:
        if name not in PLACE_FEATURES:
            raise ValueError(f"unknown place feature {name!r} (known: {list(PLACE_FEATURES)})")
        self.name = name
        self.bow = BagOfWords(num_words, pyramid=pyramid, seed=seed) if name in _BOW else None
        self._gabor = None

    @property
    def is_histogram(self) -> bool:
        """Whether the vector is non-negative (histogram kernels apply)."""
        return self.name != "gist"

    def local(self, rgb: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Local descriptors ``(N, D)`` and their positions ``(N, 2)`` (bag-of-words features)."""
        if self.name.startswith("hog"):
            block = 2 if self.name.startswith("hog2x2") else 3
            cells = hog_cells(to_gray(rgb), cell=_HOG_CELL, weight=valid)
            blocks = hog_blocks(cells, block=block)
            r, c = blocks.shape[:2]
            vv, uu = np.mgrid[0:r, 0:c]
            centre = ((vv + block / 2) * _HOG_CELL, (uu + block / 2) * _HOG_CELL)
            inside = valid[np.minimum(centre[0], valid.shape[0] - 1).astype(int), np.minimum(centre[1], valid.shape[1] - 1).astype(int)]
            pos = np.stack([centre[1][inside], centre[0][inside]], axis=1).astype(np.float32)
            return blocks[inside].astype(np.float32), pos
        if self.name == "dsift_bow":
            return dense_sift(to_gray(rgb), valid, step=8, size=16.0)
        if self.name == "ssim_bow":
            return self_similarity(rgb, valid, step=8)
        colour = self.name.split("_")[1]
        return phow(rgb, valid, colour=colour, sizes=(8.0, 16.0), step=8)

    def fit(self, images: list[tuple[np.ndarray, np.ndarray]]) -> PlaceFeature:
        """Learn the vocabulary from ``(rgb, valid)`` training images (no-op for global features)."""
        if self.bow is not None:
            self.bow.fit([self.local(rgb, valid)[0] for rgb, valid in images])
        return self

    def transform(self, rgb: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """The feature vector of one image (float64)."""
        rgb = np.asarray(rgb)
        valid = np.asarray(valid, bool)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or valid.shape != rgb.shape[:2]:
            raise ValueError(f"need rgb (H, W, 3) and valid (H, W), got {rgb.shape} and {valid.shape}")
        if self.bow is not None:
            desc, pos = self.local(rgb, valid)
            return self.bow.encode(desc, pos, valid.shape)
        if self.name == "gist":
            if self._gabor is None:
                self._gabor = gabor_bank(128)
            gray = np.where(valid, to_gray(rgb), 0).astype(np.uint8)
            return gist(gray, bank=self._gabor)
        if self.name == "lbp_riu":
            return lbp_riu_histogram(to_gray(rgb), valid)
        if self.name == "lbp_hf":
            return lbp_hf_histogram(to_gray(rgb), valid)
        return colour_histogram(rgb, valid, space=self.name.split("_")[1])

    def get_state(self) -> dict[str, Any]:
        return self.bow.get_state() if self.bow is not None else {}

    def set_state(self, state: dict[str, Any]) -> None:
        if self.bow is not None:
            self.bow.set_state(state)
