import numpy as np
import pytest
from omnideep.baselines.features.kernels import (
    chi2_distance,
    chi2_kernel,
    exp_chi2_kernel,
    intersection_kernel,
    linear_kernel,
    rbf_kernel,
)


@pytest.fixture(scope="module")
def hists():
    rng = np.random.default_rng(1)
    x = rng.random((30, 16)) ** 3
    x[:5, :8] = 0.0  # empty bins
    return x / x.sum(axis=1, keepdims=True)


@pytest.mark.parametrize("kernel", [chi2_kernel, intersection_kernel, linear_kernel,
                                    lambda a, b: exp_chi2_kernel(a, b, mu=1.0), lambda a, b: rbf_kernel(a, b, gamma=2.0)])
def test_kernel_matrices_on_histograms_are_symmetric_positive_semidefinite(hists, kernel):
    k = kernel(hists, hists)
    np.testing.assert_allclose(k, k.T, atol=1e-12)
    assert np.linalg.eigvalsh(k).min() > -1e-9


def test_kernels_match_their_formulas(hists):
    x, y = hists[:6], hists[6:10]
    direct_d = np.array([[0.5 * sum((a - b) ** 2 / (a + b) for a, b in zip(p, q, strict=True) if a + b > 0) for q in y] for p in x])
    np.testing.assert_allclose(chi2_distance(x, y), direct_d, atol=1e-12)
    direct_k = np.array([[sum(2 * a * b / (a + b) for a, b in zip(p, q, strict=True) if a + b > 0) for q in y] for p in x])
    np.testing.assert_allclose(chi2_kernel(x, y), direct_k, atol=1e-12)
    np.testing.assert_allclose(intersection_kernel(x, y), np.minimum(x[:, None], y[None]).sum(-1), atol=1e-12)
    np.testing.assert_allclose(exp_chi2_kernel(x, y, mu=0.7), np.exp(-0.7 * direct_d), atol=1e-12)
    # A histogram with itself: chi-square kernel = its mass, distance 0.
    np.testing.assert_allclose(np.diag(chi2_kernel(x, x)), 1.0, atol=1e-12)


def test_histogram_kernels_reject_negative_features():
    with pytest.raises(ValueError, match="non-negative"):
        chi2_kernel(np.array([[-1.0, 2.0]]), np.array([[1.0, 2.0]]))
    with pytest.raises(ValueError, match="dimensions differ"):
        linear_kernel(np.zeros((2, 3)), np.zeros((2, 4)))
