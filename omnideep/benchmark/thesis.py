"""The thesis's own figures, quoted beside ours in the perception benchmark.

Each entry names the thesis table it comes from. The thesis evaluated on COLD / TU Dortmund
images with its own splits (Dataset I: seen environments; Dataset II: another building or
camera), so these are reference points, not the same experiment: our ``test`` split plays
Dataset I and ``shift`` Dataset II.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["THESIS", "ThesisFigure"]


@dataclass(frozen=True)
class ThesisFigure:
    """One thesis figure: ``value`` of ``metric`` on Dataset I (``test``) and, where the thesis
    gives it, Dataset II (``shift``); ``source`` names the table."""

    metric: str
    test: float | tuple[float, float] | None
    shift: float | tuple[float, float] | None
    source: str
    method: str


#: The thesis's best engineered result per task (the figures the issues quote as targets).
THESIS: dict[str, ThesisFigure] = {
    "freespace": ThesisFigure(
        "FPR / TPR", (0.032, 0.958), None, "table 2.1", "stacked generalisation of the five experts"
    ),
    "semantic": ThesisFigure("pixel accuracy", 0.86, 0.80, "tables 4.1 / 4.2", "superpixel random forest"),
    "layout": ThesisFigure("pixel accuracy", 0.76, None, "table 5.1", "cascade random forest"),
    "place": ThesisFigure("accuracy", 0.908, None, "table 6.4", "kernel combination of features"),
    "door": ThesisFigure("AP", None, None, "section 7.5 (no AP reported)", "HOG pyramid random forest"),
    "rejection": ThesisFigure(
        "error at 0 % -> 20 % rejection", (0.152, 0.102), None, "table 3.2 (pixel-wise)", "fuzzy ensemble, ignorance"
    ),
}
