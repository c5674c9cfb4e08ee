"""Helpers of the dataset tests (a module with a unique name, importable from the tests)."""

from __future__ import annotations

import numpy as np

from omnideep.frame import Frame


def random_frame(rng: np.random.Generator, *, index: int = 0, size: int = 16, doors: int = 2) -> Frame:
    """A frame of random arrays with the documented shapes and dtypes (``size x size`` omni image)."""
    h = w = size
    valid = np.zeros((h, w), bool)
    valid[2:-2, 2:-2] = True
    return Frame(
        omni_rgb=rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
        rangecam_depth=rng.random((6, 8), dtype=np.float32),
        laser=rng.random(181, dtype=np.float32) * 8,
        sonar=rng.random(16, dtype=np.float32) * 5,
        odometry=rng.random(3),
        pose=rng.random(3),
        omni_range=rng.random((h, w), dtype=np.float32),
        omni_semantic=rng.integers(0, 5, (h, w), dtype=np.uint8),
        omni_layout=rng.integers(0, 3, (h, w), dtype=np.uint8),
        omni_instance=rng.integers(0, 9, (h, w), dtype=np.int32),
        omni_valid=valid,
        doors=rng.random((doors, 7), dtype=np.float32),
        place=int(rng.integers(0, 4)),
        time=0.2 * index,
        sequence=1,
        index=index,
        extra={"building": np.int32(3)},
    )


def dataset_files(root) -> dict[str, bytes]:
    """Every file under a dataset folder, by relative path."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
