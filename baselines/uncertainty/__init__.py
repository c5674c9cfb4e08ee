"""Fuzzy preference structures of the classical free-space classifiers (thesis ch. 3).

:mod:`.preference` holds the formulas; :class:`omnideep.baselines.uncertainty.fuzzy.FuzzyFreespace`
is the ``fuzzy`` free-space method (registered in ``omnideep.baselines.freespace.METHODS``).
"""

from omnideep.baselines.uncertainty.preference import (
    PreferenceStructure,
    decompose,
    ensemble_preference,
    pairwise_scores,
    region_quantile,
)

__all__ = ["PreferenceStructure", "decompose", "ensemble_preference", "pairwise_scores", "region_quantile"]
