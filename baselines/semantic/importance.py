"""Out-of-bag importance of feature groups for a random forest (thesis Fig. 4.11).

Breiman's permutation importance on each tree's out-of-bag samples, with the columns of one
group permuted together: the mean decrease in accuracy when the forest can no longer use
that group.
"""

from __future__ import annotations

import numpy as np

__all__ = ["oob_group_importance"]


def oob_group_importance(
    forest, x: np.ndarray, y: np.ndarray, groups: dict[str, list[int]], *, seed: int = 0
) -> dict[str, float]:
    """Mean decrease in out-of-bag accuracy per feature group.

    Steps per tree: (1) its out-of-bag rows (those not in ``forest.estimators_samples_``);
    (2) accuracy on them; (3) for each group, the rows of that group's columns shuffled
    jointly, accuracy again; the drop is averaged over the trees.

    Args:
        forest: a fitted ``sklearn.ensemble.RandomForestClassifier`` (``bootstrap=True``).
        x: ``(N, F)`` the training features it was fitted on.
        y: ``(N,)`` the training targets.
        groups: group name -> column indices.

    Returns:
        group name -> mean accuracy decrease (0.1 = ten points lost).
    """
    if not getattr(forest, "bootstrap", False):
        raise ValueError("out-of-bag importance needs a forest trained with bootstrap=True")
    x = np.asarray(x, np.float32)
    y_idx = np.searchsorted(forest.classes_, np.asarray(y))
    rng = np.random.default_rng(seed)
    drops = {g: [] for g in groups}
    n = len(x)
    for tree, in_bag in zip(forest.estimators_, forest.estimators_samples_, strict=True):
        oob = np.setdiff1d(np.arange(n), in_bag)
        if len(oob) == 0:
            continue
        xo, yo = x[oob], y_idx[oob]
        base = float((tree.predict(xo) == yo).mean())
        for g, columns in groups.items():
            xp = xo.copy()
            xp[:, columns] = xo[rng.permutation(len(xo))][:, columns]
            drops[g].append(base - float((tree.predict(xp) == yo).mean()))
    return {g: float(np.mean(v)) if v else 0.0 for g, v in drops.items()}
