import numpy as np
import pytest
from omnideep.baselines.features.ssim import log_polar_bins, self_similarity

# reach = radius + patch // 2 = 22; (69 - 1 - 2 * 22) is a multiple of the step 8, so the grid
# is symmetric and a 90 degree rotation maps grid points onto grid points.
SIZE = 69


def _stripes(vertical: bool, colours=((200, 40, 40), (40, 40, 200)), period: int = 6) -> np.ndarray:
    idx = (np.arange(SIZE) // (period // 2)) % 2
    band = idx[None, :] if vertical else idx[:, None]
    band = np.broadcast_to(band, (SIZE, SIZE))
    return np.where(band[..., None] == 0, np.array(colours[0]), np.array(colours[1])).astype(np.uint8)


def _blobs(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.zeros((SIZE, SIZE, 3), np.uint8) + 90
    for _ in range(25):
        v, u, r = rng.integers(0, SIZE, 2).tolist() + [int(rng.integers(2, 7))]
        vv, uu = np.ogrid[:SIZE, :SIZE]
        img[(vv - v) ** 2 + (uu - u) ** 2 <= r * r] = rng.integers(0, 255, 3)
    return img


def test_log_polar_bins_cover_every_bin_and_reject_too_small_regions():
    bins = log_polar_bins(20)
    assert bins.shape == (41 * 41,)
    assert set(np.unique(bins)) == set(range(-1, 80))
    assert bins[20 * 41 + 20] == -1  # the centre offset is never binned
    with pytest.raises(ValueError, match="larger radius"):
        log_polar_bins(8)


def test_descriptors_are_80_values_in_unit_range_on_the_mask_only():
    img = _blobs()
    mask = np.zeros((SIZE, SIZE), bool)
    mask[:, : SIZE // 2] = True
    desc, pos = self_similarity(img, mask)
    assert desc.shape[1] == 80 and len(desc) == len(pos) > 0
    assert desc.min() >= 0.0 and desc.max() <= 1.0 + 1e-6
    assert (pos[:, 0] < SIZE // 2).all()


def test_self_similarity_ignores_colour_but_sees_layout():
    """Same stripes in other colours give the same descriptors; turned stripes do not."""
    a, _ = self_similarity(_stripes(True))
    b, _ = self_similarity(_stripes(True, colours=((30, 160, 30), (230, 230, 60))))
    c, _ = self_similarity(_stripes(False))
    assert a.shape == b.shape == c.shape
    assert np.abs(a - b).max() < 0.05
    assert np.abs(a - c).mean() > 0.2


def test_rotating_the_image_by_90_degrees_rolls_the_angular_bins():
    img = _blobs(1)
    d0, p0 = self_similarity(img)
    d1, p1 = self_similarity(np.ascontiguousarray(np.rot90(img)))
    # np.rot90: pixel (u, v) moves to (v, W - 1 - u); offsets turn by -90 degrees = 5 of 20 bins.
    where = {(int(u), int(v)): i for i, (u, v) in enumerate(p1)}
    pairs = [(i, where[(int(v), SIZE - 1 - int(u))]) for i, (u, v) in enumerate(p0) if (int(v), SIZE - 1 - int(u)) in where]
    assert len(pairs) > 10
    a = d0[[i for i, _ in pairs]].reshape(-1, 4, 20)
    b = d1[[j for _, j in pairs]].reshape(-1, 4, 20)
    rolled = np.roll(a, -5, axis=2)
    assert np.mean(np.abs(b - rolled) < 1e-4) > 0.97
    assert np.abs(b - a).mean() > 10 * np.abs(b - rolled).mean()
