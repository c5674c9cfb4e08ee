"""EKF door localisation from door-post bearings and odometry (thesis 7.6.4, eqs. 7.6.9-7.6.11).

The state is the robot's pose in the **door frame** and the door's width,
``s = (x, y, theta, w)``: origin at the centre of the opening, ``x`` along the door's normal
pointing away from the side the robot sees it from (through the door), ``y`` along the door
line towards the post the robot sees on its left. The posts stand at ``(0, +w/2)`` (left) and
``(0, -w/2)`` (right). A robot in front of the door has ``x < 0``; aligned with the opening,
``y = 0`` and ``theta = 0``.

Steps per frame:

1. **motion_model** (7.6.9): the odometry increment between two frames, decomposed into
   ``(rot1, trans, rot2)`` (:func:`omnideep.sim.odometry.decompose_motion`), moves the pose::

       (x, y, theta)- = (x, y, theta)+ + (trans cos(theta + rot1), trans sin(theta + rot1), rot1 + rot2)

   with covariance ``G P G^T + V M V^T`` (``M`` from ``alpha1..alpha4``, Thrun et al. table 5.6).
2. **initialise** (the thesis uses the first two consecutive measurements; we use every view
   since the door was first seen, which is far less noisy): each post's rays from the views
   so far, placed in the current frame by odometry, are intersected in the least-squares
   sense (:func:`triangulate_rays`; :func:`triangulate` is the two-view case) to give the
   posts' ranges ``k1, k2``; :func:`door_pose_from_posts`
   (7.6.10) gives the door's centre ``(x_d, y_d)`` and direction in the robot frame (the
   thesis's ``theta_d`` is the door line's direction; its denominator is printed
   ``k1 cos(beta1) - k2 sin(beta2)``, a typo for ``k2 cos(beta2)``; the door frame's ``x`` is the
   normal, ``theta_d - pi / 2``), and :func:`robot_in_door_frame` (7.6.11) inverts it into the
   state. Views are collected until the rays to each post spread over ``min_parallax`` and
   each post is triangulated to ``init_std``; the
   initial covariance is the triangulation's, propagated through these steps (a numerical
   Jacobian), and a prior on the door width (``width_prior``) is applied once.
3. **correct**: the standard bearing-only EKF update with the measurement ``z = (beta1,
   beta2)``, ``h(s) = atan2(+-w/2 - y, -x) - theta`` and its analytic Jacobian. The thesis
   corrects with the triangulated pose of step 2 as a direct measurement (``H = I``); from
   two nearby views that pose is very noisy (1.5 deg of bearing noise at 2 deg of parallax
   gives range errors of the order of the range itself), while the bearings of every frame
   constrain the state directly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from omnideep.config import check_fields, config_from_dict
from omnideep.sim.odometry import OdometryConfig, decompose_motion
from omnideep.sim.robot import pose_between, pose_compose, wrap_angle

__all__ = [
    "DoorEKFConfig",
    "motion_model",
    "triangulate",
    "door_pose_from_posts",
    "robot_in_door_frame",
    "door_measurement",
    "triangulate_rays",
    "bearing_model",
    "DoorEKF",
]


@dataclass(frozen=True)
class DoorEKFConfig:
    """Noise and gating of the door EKF.

    Attributes:
        bearing_std: standard deviation of a post bearing, radians.
        odometry: odometry noise ``alpha1..alpha4`` of the motion model.
        min_parallax: the rays to each post must spread over at least this angle before
            they initialise the filter, radians.
        max_views: views kept for the initialisation (the oldest are dropped), frames.
        init_std: the filter starts once each post is triangulated to this standard
            deviation (along its worst axis), metres.
        max_range: triangulated posts farther than this are rejected, metres.
        process_floor: variance added per prediction to every pose component (model error).
        width_std: process noise of the door width per frame, metres.
        width_prior: expected door width (the simulator's doors are 0.9-1.1 m), metres.
        width_prior_std: its standard deviation, metres (applied once, at initialisation).
    """

    bearing_std: float = math.radians(1.5)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    min_parallax: float = math.radians(8.0)
    max_views: int = 50
    init_std: float = 0.15
    max_range: float = 8.0
    process_floor: float = 1e-6
    width_std: float = 0.005
    width_prior: float = 1.0
    width_prior_std: float = 0.1

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "bearing_std": self.bearing_std > 0,
                "min_parallax": 0 < self.min_parallax < math.pi / 2,
                "max_views": self.max_views >= 2,
                "init_std": self.init_std > 0,
                "max_range": self.max_range > 0,
                "process_floor": self.process_floor >= 0,
                "width_std": self.width_std >= 0,
                "width_prior": self.width_prior > 0,
                "width_prior_std": self.width_prior_std > 0,
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "door_ekf") -> DoorEKFConfig:
        return config_from_dict(cls, data, source=source)


def motion_model(
    state: np.ndarray,
    cov: np.ndarray,
    rot1: float,
    trans: float,
    rot2: float,
    odometry: OdometryConfig,
    process_floor: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """EKF prediction with the odometry motion model (eq. 7.6.9).

    Args:
        state: ``(3,)`` pose ``(x, y, theta)``.
        cov: ``(3, 3)`` covariance.
        rot1, trans, rot2: the odometry increment, radians, metres, radians.
        odometry: noise parameters.
        process_floor: variance added to each component.

    Returns:
        ``(state-, cov-)``.
    """
    s = np.asarray(state, np.float64)
    heading = s[2] + rot1
    c, si = math.cos(heading), math.sin(heading)
    pred = np.array([s[0] + trans * c, s[1] + trans * si, float(wrap_angle(s[2] + rot1 + rot2))])
    g = np.array([[1.0, 0.0, -trans * si], [0.0, 1.0, trans * c], [0.0, 0.0, 1.0]])
    v = np.array([[-trans * si, c, 0.0], [trans * c, si, 0.0], [1.0, 0.0, 1.0]])
    a = odometry
    m = np.diag(
        [
            a.alpha1 * rot1**2 + a.alpha2 * trans**2,
            a.alpha3 * trans**2 + a.alpha4 * (rot1**2 + rot2**2),
            a.alpha1 * rot2**2 + a.alpha2 * trans**2,
        ]
    )
    return pred, g @ cov @ g.T + v @ m @ v.T + process_floor * np.eye(3)


def triangulate(
    bearing_then: float, bearing_now: float, motion: np.ndarray, *, min_parallax: float = 0.0
) -> np.ndarray | None:
    """A landmark's position in the current robot frame from two bearings.

    Args:
        bearing_then: bearing at the earlier pose, radians (that pose's frame).
        bearing_now: bearing at the current pose, radians.
        motion: ``(3,)`` current pose in the earlier pose's frame (``pose_between(then, now)``).
        min_parallax: rays crossing at a smaller angle give None, radians.

    Returns:
        ``(2,)`` position, metres, or None when the rays do not meet in front of both poses.
    """
    m = np.asarray(motion, np.float64)
    da = np.array([math.cos(bearing_then), math.sin(bearing_then)])
    db_dir = m[2] + bearing_now
    db = np.array([math.cos(db_dir), math.sin(db_dir)])
    parallax = abs(float(wrap_angle(db_dir - bearing_then)))
    if min(parallax, math.pi - parallax) < max(min_parallax, 1e-9):
        return None
    # Solve t_a da = m_xy + t_b db.
    a = np.stack([da, -db], axis=1)
    t = np.linalg.solve(a, m[:2])
    if t[0] <= 0 or t[1] <= 0:
        return None
    return pose_between(m, np.array([*(t[0] * da), 0.0]))[:2]


def door_pose_from_posts(k1: float, beta1: float, k2: float, beta2: float) -> np.ndarray:
    """The door's pose in the robot frame from its posts (eq. 7.6.10).

    Args:
        k1, beta1: range (m) and bearing (rad) of the left post.
        k2, beta2: range and bearing of the right post.

    Returns:
        ``(3,)`` ``(x_d, y_d, theta_d)``: the opening's centre and the door normal's direction
        (the line's direction ``atan2(k1 sin b1 - k2 sin b2, k1 cos b1 - k2 cos b2)`` minus pi/2).
    """
    x1, y1 = k1 * math.cos(beta1), k1 * math.sin(beta1)
    x2, y2 = k2 * math.cos(beta2), k2 * math.sin(beta2)
    line = math.atan2(y1 - y2, x1 - x2)
    return np.array([(x1 + x2) / 2.0, (y1 + y2) / 2.0, float(wrap_angle(line - math.pi / 2))])


def robot_in_door_frame(door: np.ndarray) -> np.ndarray:
    """The robot's pose in the door frame from the door's pose in the robot frame (eq. 7.6.11)."""
    x, y, th = np.asarray(door, np.float64)
    c, s = math.cos(th), math.sin(th)
    return np.array([-x * c - y * s, x * s - y * c, float(wrap_angle(-th))])


def door_measurement(
    bearings_then: np.ndarray,
    bearings_now: np.ndarray,
    motion: np.ndarray,
    *,
    min_parallax: float = 0.0,
    max_range: float = math.inf,
) -> np.ndarray | None:
    """Steps 2-4: the robot's pose in the door frame from the posts' bearings at two poses.

    Args:
        bearings_then: ``(2,)`` (left, right) post bearings at the earlier pose, radians.
        bearings_now: ``(2,)`` (left, right) bearings now.
        motion: ``(3,)`` current pose in the earlier pose's frame.
        min_parallax: see :func:`triangulate`.
        max_range: posts farther than this give None, metres.

    Returns:
        ``(3,)`` pseudo-measurement ``z``, or None when a post cannot be triangulated.
    """
    posts = []
    for then, now in zip(bearings_then, bearings_now, strict=True):
        p = triangulate(float(then), float(now), motion, min_parallax=min_parallax)
        if p is None or math.hypot(*p) > max_range:
            return None
        posts.append(p)
    (x1, y1), (x2, y2) = posts
    door = door_pose_from_posts(
        math.hypot(x1, y1), math.atan2(y1, x1), math.hypot(x2, y2), math.atan2(y2, x2)
    )
    return robot_in_door_frame(door)


def triangulate_rays(
    origins: np.ndarray, angles: np.ndarray, bearing_std: float, *, iterations: int = 8
) -> tuple[np.ndarray | None, np.ndarray]:
    """Maximum-likelihood intersection of 2D rays (multi-view bearing-only triangulation).

    Steps: (1) linear least squares: each ray ``i`` from ``o_i`` along angle ``a_i``
    constrains the point by ``n_i . (p - o_i) = 0`` with ``n_i = (-sin a_i, cos a_i)``;
    (2) Gauss-Newton on the angular residuals ``atan2(p - o_i) - a_i`` (the linear solution is
    biased towards the views when the rays are nearly parallel); (3) covariance
    ``bearing_std^2 (J^T J)^-1``.

    Args:
        origins: ``(N, 2)`` ray origins, metres.
        angles: ``(N,)`` ray directions, radians.
        bearing_std: standard deviation of a bearing, radians.
        iterations: Gauss-Newton iterations.

    Returns:
        ``(point (2,), covariance (2, 2))``; point None when the rays are (nearly) parallel or
        the point lies behind a view.
    """
    o = np.asarray(origins, np.float64)
    a = np.asarray(angles, np.float64)
    n = np.stack([-np.sin(a), np.cos(a)], axis=1)
    normal = n.T @ n
    if np.linalg.cond(normal) > 1e8:
        return None, np.eye(2)
    # Step 1: linear solution.
    p = np.linalg.solve(normal, n.T @ np.sum(n * o, axis=1))
    cov = np.eye(2)
    for _ in range(iterations + 1):
        # Step 2: angular residuals and their Jacobian.
        d = p - o
        q = np.maximum(np.sum(d * d, axis=1), 1e-12)
        r = np.arctan2(
            np.sin(np.arctan2(d[:, 1], d[:, 0]) - a), np.cos(np.arctan2(d[:, 1], d[:, 0]) - a)
        )
        jac = np.stack([-d[:, 1] / q, d[:, 0] / q], axis=1)
        jtj = jac.T @ jac
        if np.linalg.cond(jtj) > 1e10:
            return None, np.eye(2)
        cov = bearing_std**2 * np.linalg.inv(jtj)
        step = np.linalg.solve(jtj, jac.T @ r)
        p = p - step
    ahead = np.sum((p - o) * np.stack([np.cos(a), np.sin(a)], axis=1), axis=1)
    if np.any(ahead <= 0):
        return None, cov
    return p, cov


def bearing_model(state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Predicted post bearings ``(left, right)`` of a state and their ``(2, 4)`` Jacobian.

    Args:
        state: ``(4,)`` ``(x, y, theta, w)``, the robot in the door frame and the door width.
    """
    x, y, th, w = np.asarray(state, np.float64)
    h = np.zeros(2)
    jac = np.zeros((2, 4))
    for i, sign in enumerate((1.0, -1.0)):
        dx, dy = -x, sign * w / 2.0 - y
        q = max(dx * dx + dy * dy, 1e-12)
        h[i] = float(wrap_angle(math.atan2(dy, dx) - th))
        jac[i] = [dy / q, -dx / q, -1.0, sign * 0.5 * dx / q]
    return h, jac


class DoorEKF:
    """Tracks the robot's pose relative to one door, and the door's width.

    Args:
        config: noise and gating.
    """

    def __init__(self, config: DoorEKFConfig = DoorEKFConfig()) -> None:
        self.config = config
        self.state: np.ndarray | None = None
        self.cov: np.ndarray | None = None
        self._odom: np.ndarray | None = None
        self._views: list[tuple[np.ndarray, np.ndarray]] = []  # (odometry, bearings) before init

    @property
    def initialized(self) -> bool:
        return self.state is not None

    @property
    def pose(self) -> np.ndarray | None:
        """``(3,)`` the robot's pose in the door frame, or None before initialisation."""
        return None if self.state is None else self.state[:3].copy()

    def reset(self) -> None:
        """Forget the door."""
        self.state = self.cov = self._odom = None
        self._views = []

    def door_in_odom(self, odometry: np.ndarray) -> np.ndarray | None:
        """The door frame's pose in the odom frame, given the current odometry (None if unknown)."""
        if self.state is None:
            return None
        o = np.asarray(odometry, np.float64)
        # odom <- robot <- door: the door's pose in the robot frame is the inverse of the state's pose.
        return pose_compose(o, pose_between(self.state[:3], np.zeros(3)))

    def start_from(
        self,
        odometry: np.ndarray,
        door_in_odom: np.ndarray,
        width: float,
        std: tuple[float, float, float, float] = (0.15, 0.15, math.radians(5.0), 0.1),
    ) -> None:
        """Start tracking a door known in the odom frame (a door traversed before, remembered
        by :class:`omnideep.navigation.door_passing.DoorMemory`), without triangulating it.

        Args:
            odometry: ``(3,)`` odometry pose now.
            door_in_odom: ``(3,)`` the door frame's pose in the odom frame.
            width: the door's width, metres.
            std: standard deviations of ``(x, y, theta, w)`` (metres, radians, metres).
        """
        o = np.asarray(odometry, np.float64).reshape(3)
        door = np.asarray(door_in_odom, np.float64).reshape(3)
        if not width > 0:
            raise ValueError(f"DoorEKF.start_from: width must be > 0 m, got {width}")
        self.state = np.array([*pose_between(door, o), float(width)])
        self.cov = np.diag(np.square(np.asarray(std, np.float64)))
        self._odom = o
        self._views = []

    def predicted_pose(self, odometry: np.ndarray) -> np.ndarray | None:
        """``(3,)`` the robot's pose in the door frame predicted at ``odometry`` (the mean of
        the motion model from the last update; the state is not changed), or None before
        initialisation."""
        if self.state is None or self._odom is None:
            return None
        return pose_compose(
            self.state[:3], pose_between(self._odom, np.asarray(odometry, np.float64))
        )

    def predicted_bearings(self, odometry: np.ndarray) -> tuple[float, float] | None:
        """The post bearings ``(left, right)`` the state predicts at ``odometry``
        (:meth:`predicted_pose`), or None before initialisation."""
        pose = self.predicted_pose(odometry)
        if pose is None or self.state is None:
            return None
        h, _ = bearing_model(np.array([*pose, self.state[3]]))
        return float(h[0]), float(h[1])

    def _initialise(self, o: np.ndarray, b: np.ndarray) -> None:
        c = self.config
        self._views.append((o, b))
        if len(self._views) > c.max_views:
            self._views.pop(0)
        rel = pose_between(
            o, np.stack([v[0] for v in self._views])
        )  # (N, 3) views in the current frame
        bearings = np.stack([v[1] for v in self._views])  # (N, 2)
        posts, covs = [], []
        for k in range(2):
            angle = rel[:, 2] + bearings[:, k]
            spread = np.ptp(np.unwrap(angle))
            if spread < c.min_parallax:
                return
            p, cov = triangulate_rays(rel[:, :2], angle, c.bearing_std)
            if p is None or math.hypot(*p) > c.max_range:
                return
            if math.sqrt(float(np.linalg.eigvalsh(cov)[-1])) > c.init_std:
                return
            posts.append(p)
            covs.append(cov)

        def state_of(x: np.ndarray) -> np.ndarray:
            x1, y1, x2, y2 = x
            door = door_pose_from_posts(
                math.hypot(x1, y1), math.atan2(y1, x1), math.hypot(x2, y2), math.atan2(y2, x2)
            )
            return np.array([*robot_in_door_frame(door), math.hypot(x1 - x2, y1 - y2)])

        x0 = np.concatenate(posts)
        z = state_of(x0)
        jac = np.zeros((4, 4))
        eps = 1e-6
        for i in range(4):
            dx = np.zeros(4)
            dx[i] = eps
            d = state_of(x0 + dx) - state_of(x0 - dx)
            d[2] = float(wrap_angle(d[2]))
            jac[:, i] = d / (2 * eps)
        cov_posts = np.zeros((4, 4))
        cov_posts[:2, :2], cov_posts[2:, 2:] = covs
        self.state = z
        self.cov = jac @ cov_posts @ jac.T + 1e-6 * np.eye(4)
        self._views = []
        # The width prior, as one linear measurement of the state's last component.
        h = np.array([0.0, 0.0, 0.0, 1.0])
        gain = self.cov @ h / (h @ self.cov @ h + c.width_prior_std**2)
        self.state = self.state + gain * (c.width_prior - self.state[3])
        self.state[2] = float(wrap_angle(self.state[2]))
        self.cov = self.cov - np.outer(gain, h @ self.cov)

    def update(
        self, odometry: np.ndarray, bearings: tuple[float, float] | None
    ) -> np.ndarray | None:
        """One frame: predict with the odometry increment, correct with the post bearings.

        Args:
            odometry: ``(3,)`` odometry pose now.
            bearings: ``(left, right)`` post bearings now, radians, or None when the door is
                not seen.

        Returns:
            ``(3,)`` estimate of the robot's pose in the door frame, or None before
            initialisation.
        """
        c = self.config
        o = np.asarray(odometry, np.float64).reshape(3)
        # Step 1: predict.
        if self.state is not None and self._odom is not None:
            rot1, trans, rot2 = (float(a) for a in decompose_motion(self._odom, o))
            pose, cov3 = motion_model(
                self.state[:3], self.cov[:3, :3], rot1, trans, rot2, c.odometry, c.process_floor
            )
            # Cross terms between the pose and the width follow the pose's Jacobian.
            heading = self.state[2] + rot1
            jg = np.array(
                [
                    [1.0, 0.0, -trans * math.sin(heading)],
                    [0.0, 1.0, trans * math.cos(heading)],
                    [0.0, 0.0, 1.0],
                ]
            )
            cross = jg @ self.cov[:3, 3]
            self.state = np.array([*pose, self.state[3]])
            cov = np.empty((4, 4))
            cov[:3, :3] = cov3
            cov[:3, 3] = cov[3, :3] = cross
            cov[3, 3] = self.cov[3, 3] + c.width_std**2
            self.cov = cov
        self._odom = o
        if bearings is None:
            return self.pose
        b = np.asarray(bearings, np.float64).reshape(2)
        # Step 2: initialise.
        if self.state is None:
            self._initialise(o, b)
            return self.pose
        # Step 3: correct with the bearings.
        h, jac = bearing_model(self.state)
        innovation = np.array([float(wrap_angle(b[0] - h[0])), float(wrap_angle(b[1] - h[1]))])
        s_cov = jac @ self.cov @ jac.T + c.bearing_std**2 * np.eye(2)
        gain = self.cov @ jac.T @ np.linalg.inv(s_cov)
        self.state = self.state + gain @ innovation
        self.state[2] = float(wrap_angle(self.state[2]))
        self.state[3] = max(self.state[3], 0.1)
        self.cov = (np.eye(4) - gain @ jac) @ self.cov
        self.cov = 0.5 * (self.cov + self.cov.T)
        return self.pose
