"""Furniture legs in a laser scan, and the gaps between them (not in the thesis).

A table or a chair stands on thin legs; its top or seat overhangs the space between them.
The floor-only bird's-eye free space sees the floor under a table top (a top edge ``e``
metres away lands on the ground plane at ``e H / (H - h)``, about ``3 e`` for the camera at
1.1 m and a 0.75 m top), and the laser, 0.3 m above the floor, passes between the legs. So
the robot could drive at a table between two legs and touch its top. The scan shows the legs
themselves: short, narrow runs of hits standing clear of what is behind them. The gap between
two legs no farther apart than the widest table is taken for furniture too, and marked as an
obstacle in the grid the behaviors see (:func:`omnideep.navigation.avoidance.with_laser_obstacles`).

Steps per scan:

1. ``segment``: consecutive hits whose ranges differ by less than ``jump`` form one run;
2. ``legs``: a run is a leg when its chord (first to last hit) is at most ``leg_width`` and
   both beams beside it read farther by more than ``jump`` (or no hit): it stands clear of the
   background. A wall's end seen edge-on (a jamb face, the wall's 0.15 m thickness) is wider;
3. ``gaps``: every pair of legs within ``max_span`` of each other whose joining segment passes
   no nearer than ``clearance`` to the robot's centre (legs either side of the robot are not
   one piece of furniture in its way).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from omnideep.config import check_fields

__all__ = ["LegConfig", "scan_legs", "leg_gaps"]


@dataclass(frozen=True)
class LegConfig:
    """Parameters of the leg detector.

    Attributes:
        leg_width: a leg's chord at most, metres (table legs 0.05 m, chair legs 0.036 m in
            :mod:`omnideep.sim.furniture`; a person's leg, 0.12 m or more, is not one).
        jump: range step that separates two runs of hits, metres.
        reach: legs farther than this from the scanner are ignored, metres.
        max_span: legs at most this far apart are joined, metres (the widest table, 2.4 m:
            its legs are 2.28 m apart, and a leg's centre is measured to a few centimetres).
        clearance: a gap is kept only when its segment passes at least this far from the
            robot's centre, metres.
    """

    leg_width: float = 0.09
    jump: float = 0.15
    reach: float = 3.0
    max_span: float = 2.4
    clearance: float = 0.35

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "leg_width": self.leg_width > 0,
                "jump": self.jump > 0,
                "reach": self.reach > 0,
                "max_span": self.max_span > 0,
                "clearance": self.clearance >= 0,
            },
        )


def scan_legs(
    ranges: np.ndarray,
    azimuths: np.ndarray,
    *,
    mount_x: float = 0.0,
    max_range: float = math.inf,
    config: LegConfig = LegConfig(),
) -> np.ndarray:
    """Steps 1-2: the legs in one scan.

    Args:
        ranges: ``(N,)`` laser ranges, metres.
        azimuths: ``(N,)`` beam azimuths, robot frame, radians, increasing.
        mount_x: the scanner's position on the robot's ``x`` axis, metres.
        max_range: readings at or beyond this are no hit, metres.
        config: the detector's parameters.

    Returns:
        ``(M, 2)`` robot-frame ``x, y`` of each leg's centre, metres.
    """
    r = np.asarray(ranges, np.float64)
    a = np.asarray(azimuths, np.float64)
    if r.ndim != 1 or r.shape != a.shape:
        raise ValueError(f"laser ranges {r.shape} and azimuths {a.shape} must both be (N,)")
    hit = np.isfinite(r) & (r < max_range - 1e-6)
    far = np.where(hit, r, np.inf)
    # Step 1: segment: a new run starts where the range steps by more than `jump`.
    with np.errstate(invalid="ignore"):
        step = np.abs(np.diff(far))
    breaks = ~(step < config.jump)  # inf - inf is nan: a no-hit beam breaks too
    starts = np.concatenate([[0], np.flatnonzero(breaks) + 1])
    ends = np.concatenate([np.flatnonzero(breaks), [len(r) - 1]])
    px = mount_x + np.where(hit, r, 0.0) * np.cos(a)
    py = np.where(hit, r, 0.0) * np.sin(a)
    legs = []
    for s, e in zip(starts, ends, strict=True):
        # Step 2: a narrow run of hits with farther readings (or none) on both sides; a run
        # at the scan's edge is not known to stand clear.
        if not hit[s] or s == 0 or e == len(r) - 1 or r[s] > config.reach:
            continue
        if not (far[s - 1] > far[s] + config.jump and far[e + 1] > far[e] + config.jump):
            continue
        if math.hypot(px[e] - px[s], py[e] - py[s]) > config.leg_width:
            continue
        legs.append((px[s : e + 1].mean(), py[s : e + 1].mean()))
    return np.asarray(legs, np.float64).reshape(-1, 2)


def leg_gaps(legs: np.ndarray, config: LegConfig = LegConfig()) -> np.ndarray:
    """Step 3: the gaps between legs that can be one piece of furniture.

    Args:
        legs: ``(M, 2)`` robot-frame leg centres (:func:`scan_legs`), metres.
        config: the detector's parameters.

    Returns:
        ``(G, 2, 2)`` segment end points, robot frame, metres.
    """
    p = np.asarray(legs, np.float64).reshape(-1, 2)
    i, j = np.triu_indices(len(p), k=1)
    a, b = p[i], p[j]
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    # Distance from the robot's centre (the origin) to each segment.
    t = np.clip(-(a * d).sum(axis=1) / np.maximum(length**2, 1e-12), 0.0, 1.0)
    closest = np.hypot(*(a + t[:, None] * d).T)
    keep = (length <= config.max_span) & (closest >= config.clearance)
    return np.stack([a[keep], b[keep]], axis=1)
