"""Shared fixtures of the place-baseline tests."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def two_texture_images():
    """``make(size, n_per_class=8, seed=0) -> (images, labels)``: class 0 smooth reddish
    images, class 2 noisy bluish ones (they differ in texture and colour), as ``(rgb, valid)``."""

    def make(size: int, n_per_class: int = 8, seed: int = 0):
        rng = np.random.default_rng(seed)
        valid = np.ones((size, size), bool)
        images, labels = [], []
        for k in range(2 * n_per_class):
            cls = 0 if k % 2 == 0 else 2
            base = np.array([170, 60, 50]) if cls == 0 else np.array([50, 70, 170])
            noise = rng.normal(0, 2 if cls == 0 else 40, (size, size, 1))
            rgb = np.clip(base + noise + rng.normal(0, 8, 3), 0, 255).astype(np.uint8)
            images.append((rgb, valid))
            labels.append(cls)
        return images, np.array(labels)

    return make
