import numpy as np
import pytest
from omnideep.baselines.features.bow import BagOfWords
from omnideep.baselines.features.gist import gist
from omnideep.baselines.features.gradient import (
    dense_sift,
    hog_blocks,
    hog_cells,
    hog_pyramid,
    phow,
)


def _stripes(vertical: bool, size: int = 64) -> np.ndarray:
    s = ((np.arange(size) // 4) % 2 * 255).astype(np.uint8)
    img = np.tile(s, (size, 1))
    return img if vertical else img.T.copy()


def test_hog_cells_put_vertical_stripes_in_the_horizontal_gradient_bin():
    cells = hog_cells(_stripes(True), cell=8, bins=9)
    assert cells.shape == (8, 8, 9)
    assert np.all(cells.sum(axis=(0, 1)).argmax() in (0, 8))  # gradient along x: 0 / 180 degrees
    blocks = hog_blocks(cells, block=2)
    assert blocks.shape == (7, 7, 36)
    np.testing.assert_allclose(np.linalg.norm(blocks, axis=2), 1.0, atol=1e-6)


def test_hog_pyramid_length_and_orientation():
    v = hog_pyramid(_stripes(True).astype(float), levels=3)
    h = hog_pyramid(_stripes(False).astype(float), levels=3)
    assert v.shape == (9 * 21,)
    assert v[:9].argmax() == 0 and h[:9].argmax() == 4  # 0 vs 90 degrees (bin of pi/2)


def test_dense_sift_grid_and_normalisation():
    img = _stripes(True)
    mask = np.ones(img.shape, bool)
    mask[:, 32:] = False
    d, pos = dense_sift(img, mask, step=8, size=16)
    assert d.shape[1] == 128 and len(d) == len(pos) > 0
    assert np.all(pos[:, 0] < 32)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-5)
    assert d.max() <= 0.2 / 0.2 + 1e-6
    rgb = np.repeat(img[..., None], 3, axis=2)
    dp, pp = phow(rgb, None, colour="hsv", sizes=(8.0, 16.0))
    assert dp.shape[1] == 384 and len(dp) == len(pp)


def test_gist_is_512_values_and_sees_orientation():
    gv, gh = gist(_stripes(True, 128)), gist(_stripes(False, 128))
    assert gv.shape == gh.shape == (512,)
    assert np.linalg.norm(gv - gh) > 0.1 * np.linalg.norm(gv)


def test_bag_of_words_assigns_descriptors_to_their_cluster():
    rng = np.random.default_rng(0)
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    data = [centres[rng.integers(0, 3, 200)] + rng.normal(0, 0.1, (200, 2)) for _ in range(3)]
    bow = BagOfWords(3, seed=0).fit(data)
    h = bow.encode(np.repeat(centres[:1], 10, axis=0))
    assert h.sum() == pytest.approx(1.0) and h.max() == pytest.approx(1.0)
    pyr = BagOfWords(3, pyramid=2, seed=0).fit(data)
    hp = pyr.encode(centres[[0, 1]], positions=np.array([[1.0, 1.0], [30.0, 30.0]]), shape=(32, 32))
    assert hp.shape == (3 * 5,) and hp.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="positions"):
        pyr.encode(centres)


