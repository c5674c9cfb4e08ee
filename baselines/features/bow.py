"""Bag of visual words (thesis 6.4.1): a k-means vocabulary of local descriptors and the
histogram of nearest words (L2), optionally over a spatial pyramid (Lazebnik et al. 2006).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BagOfWords"]


class BagOfWords:
    """k-means vocabulary and word histograms.

    Args:
        num_words: vocabulary size.
        pyramid: spatial pyramid levels (1 = one histogram of the whole image; 2 adds a 2 x 2
            grid, ...); histograms of all cells are concatenated, each level weighted equally.
        max_descriptors: descriptors sampled (uniformly) to fit the vocabulary.
        seed: k-means and sampling seed.
    """

    def __init__(self, num_words: int = 200, *, pyramid: int = 1, max_descriptors: int = 20000, seed: int = 0) -> None:
        if num_words < 2:
            raise ValueError(f"num_words must be >= 2, got {num_words}")
        if pyramid < 1:
            raise ValueError(f"pyramid must be >= 1 level, got {pyramid}")
        self.num_words = int(num_words)
        self.pyramid = int(pyramid)
        self.max_descriptors = int(max_descriptors)
        self.seed = int(seed)
        self.kmeans = None

    @property
    def dim(self) -> int:
        """Length of an encoded histogram."""
        return self.num_words * sum(4**level for level in range(self.pyramid))

    def fit(self, descriptors: list[np.ndarray]) -> BagOfWords:
        """Cluster a sample of the descriptors of many images (a list of ``(N_i, D)``)."""
        from sklearn.cluster import MiniBatchKMeans
        from threadpoolctl import threadpool_limits

        data = np.concatenate([d for d in descriptors if len(d)]).astype(np.float32)
        if len(data) < self.num_words:
            raise ValueError(f"{len(data)} descriptors cannot make {self.num_words} words")
        rng = np.random.default_rng(self.seed)
        if len(data) > self.max_descriptors:
            data = data[rng.choice(len(data), self.max_descriptors, replace=False)]
        # One BLAS/OpenMP thread: k-means on small batches is far slower oversubscribed.
        with threadpool_limits(limits=1):
            self.kmeans = MiniBatchKMeans(
                n_clusters=self.num_words, random_state=self.seed, n_init=1, batch_size=4096
            ).fit(data)
        return self

    def encode(self, descriptors: np.ndarray, positions: np.ndarray | None = None, shape: tuple[int, int] | None = None) -> np.ndarray:
        """Word histogram ``(dim,)`` float64 of one image's descriptors ``(N, D)``; with a
        pyramid, ``positions (N, 2)`` ``(u, v)`` and the image ``shape (H, W)`` are needed.
        Each pyramid cell's histogram is L1-normalised by the image's descriptor count."""
        if self.kmeans is None:
            raise RuntimeError("BagOfWords.encode before fit")
        if len(descriptors) == 0:
            return np.zeros(self.dim)
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1):
            words = self.kmeans.predict(np.asarray(descriptors, np.float32))
        if self.pyramid == 1:
            h = np.bincount(words, minlength=self.num_words).astype(np.float64)
            return h / h.sum()
        if positions is None or shape is None:
            raise ValueError("a spatial pyramid needs positions and the image shape")
        parts = []
        n = len(words)
        for level in range(self.pyramid):
            cells = 2**level
            ci = np.minimum((positions[:, 0] * cells / shape[1]).astype(np.int64), cells - 1)
            ri = np.minimum((positions[:, 1] * cells / shape[0]).astype(np.int64), cells - 1)
            idx = (ri * cells + ci) * self.num_words + words
            h = np.bincount(idx, minlength=cells * cells * self.num_words).astype(np.float64)
            parts.append(h / (n * self.pyramid))
        return np.concatenate(parts)

    def get_state(self) -> dict:
        return {"kmeans": self.kmeans}

    def set_state(self, state: dict) -> None:
        self.kmeans = state["kmeans"]
