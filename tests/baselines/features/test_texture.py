import numpy as np
import pytest
from omnideep.baselines.features.texture import (
    MR8_NAMES,
    lbp_hf_histogram,
    lbp_riu_histogram,
    local_entropy,
    mr8_bank,
    mr8_responses,
)


@pytest.fixture(scope="module")
def textured():
    rng = np.random.default_rng(0)
    img = (rng.random((64, 64)) * 255).astype(np.uint8)
    img[16:48, 20:40] = 200  # a bright block so the histogram is not uniform noise only
    return img


def test_lbp_riu_unchanged_by_90_degree_rotation(textured):
    h = lbp_riu_histogram(textured)
    assert h.shape == (10 + 18 + 26,)
    np.testing.assert_allclose(lbp_riu_histogram(np.rot90(textured)), h, atol=1e-12)


def test_lbp_hf_unchanged_by_90_degree_rotation_but_raw_uniform_histogram_is_not(textured):
    h = lbp_hf_histogram(textured, scales=((8, 1.0),))
    assert h.shape == (7 * 5 + 3,)
    np.testing.assert_allclose(lbp_hf_histogram(np.rot90(textured), scales=((8, 1.0),)), h, atol=1e-9)
    stripes = np.tile((np.arange(32) // 2 % 2 * 255).astype(np.uint8), (32, 1))
    assert not np.allclose(lbp_hf_histogram(stripes), lbp_hf_histogram(textured[:32, :32]))


def test_lbp_histograms_respect_the_mask(textured):
    mask = np.zeros_like(textured, bool)
    mask[20:44, 24:36] = True  # inside the flat block: all codes are "all ones"/uniform
    h = lbp_riu_histogram(textured, mask, scales=((8, 1.0),))
    assert h.sum() == pytest.approx(1.0)
    assert h[8] == pytest.approx(1.0)  # riu2 code P: every neighbour >= centre


def test_mr8_edge_filters_prefer_their_orientation():
    img = np.zeros((41, 41), np.float32)
    img[:, 21:] = 1.0  # a vertical edge: intensity changes along x
    resp = np.abs(mr8_responses(img))[:, 20, 20]
    assert len(resp) == len(MR8_NAMES) == 14
    assert resp[MR8_NAMES.index("edge0")] > 5 * resp[MR8_NAMES.index("edge90")]
    bank = mr8_bank()
    assert all(abs(f.sum()) < 1e-5 for f in bank[:12])  # derivative filters have zero mean


def test_local_entropy_is_zero_on_flat_and_high_on_noise(textured):
    e = local_entropy(textured)
    assert e[32, 30] == pytest.approx(0.0)
    assert e[4, 4] > 4.0
