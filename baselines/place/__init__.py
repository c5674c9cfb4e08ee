"""Classical place-category baselines (thesis ch. 6): engineered whole-image features, kernel
SVMs one-vs-all, their votes and kernel combinations, and the protocol of 6.7.

``METHODS`` names the configurations of tables 6.1-6.4 that ``omnideep baseline`` can fit;
:func:`~omnideep.baselines.place.protocol.holdout_protocol` runs any configuration.
"""

from __future__ import annotations

from omnideep.baselines.place.cnn_features import PlaceCnnFeatures
from omnideep.baselines.place.ensemble import PlaceEnsemble
from omnideep.baselines.place.svm import PlaceSVM

__all__ = ["METHODS", "DEFAULT_METHOD", "PlaceSVM", "PlaceEnsemble", "PlaceCnnFeatures", "SVM_METHODS", "ENSEMBLE_METHODS"]

#: ``--method`` name -> (feature, kernel) of a single-feature SVM (table 6.1's best kernels).
SVM_METHODS: dict[str, tuple[str, str]] = {
    "phow_gray_echi2": ("phow_gray_bow", "exp_chi2"),
    "phow_hsv_echi2": ("phow_hsv_bow", "exp_chi2"),
    "phow_rgb_echi2": ("phow_rgb_bow", "exp_chi2"),
    "dsift_echi2": ("dsift_bow", "exp_chi2"),
    "hog3x3_rbf": ("hog3x3_bow", "rbf"),
    "gist_rbf": ("gist", "rbf"),
    "hog2x2_echi2": ("hog2x2_bow", "exp_chi2"),
    "lbp_rbf": ("lbp_riu", "rbf"),
    "lbp_hf_rbf": ("lbp_hf", "rbf"),
    "ssim_rbf": ("ssim_bow", "rbf"),
    "colour_rgb_echi2": ("colour_rgb", "exp_chi2"),
    "colour_hsv_echi2": ("colour_hsv", "exp_chi2"),
    "colour_lab_echi2": ("colour_lab", "exp_chi2"),
    "gist_linear": ("gist", "linear"),
    "phow_gray_linear": ("phow_gray_bow", "linear"),
}

_NL3 = ("phow_gray_bow:exp_chi2", "dsift_bow:exp_chi2", "hog3x3_bow:rbf", "gist:rbf")
#: ``--method`` name -> (members, combination): NL3 votes and KC3 kernel combinations.
ENSEMBLE_METHODS: dict[str, tuple[tuple[str, ...], str]] = {
    "majority": (_NL3, "majority"),
    "weighted_majority": (_NL3, "weighted_majority"),
    "median": (_NL3, "median"),
    "kernel_combination": (_NL3, "kernel_6.6.15"),
    "kernel_combination_616": (_NL3, "kernel_6.6.16"),
    "kernel_combination_617": (_NL3, "kernel_6.6.17"),
}


def _svm_variant(name: str, feature: str, kernel: str) -> type[PlaceSVM]:
    return type(f"PlaceSVM[{name}]", (PlaceSVM,), {"method": name, "default_feature": feature, "default_kernel": kernel})


def _ensemble_variant(name: str, members: tuple[str, ...], combination: str) -> type[PlaceEnsemble]:
    return type(f"PlaceEnsemble[{name}]", (PlaceEnsemble,), {"method": name, "default_members": members, "default_combination": combination})


#: ``--method`` name -> baseline class.
METHODS: dict[str, type] = {name: _svm_variant(name, f, k) for name, (f, k) in SVM_METHODS.items()}
METHODS.update({name: _ensemble_variant(name, m, c) for name, (m, c) in ENSEMBLE_METHODS.items()})
#: Table 6.5: learned CNN features (``--set checkpoint=PATH``, ``classifier=linear|rbf|random_forest``).
METHODS[PlaceCnnFeatures.method] = PlaceCnnFeatures
#: The thesis's best system (KC3, 90.8 %): PHOW + dense SIFT + HOG + GIST kernels weighted by eq. 6.6.15.
DEFAULT_METHOD = "kernel_combination"
