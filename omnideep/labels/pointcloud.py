"""Range-camera depth images to 3D points in the robot frame.

The range camera is a pinhole with OpenCV axes (docs/CONVENTIONS.md: ``z`` forward along the
optical axis, ``x`` right, ``y`` down) and its depth is the ``z`` depth in metres (0 = no
return). A pixel ``(u, v)`` with depth ``z`` is the camera-frame point
``z * K^-1 (u, v, 1)``, mapped to the robot frame by the 4x4 extrinsics.
"""

from __future__ import annotations

import numpy as np

__all__ = ["depth_to_points"]


def depth_to_points(
    depth: np.ndarray, K: np.ndarray, robot_from_camera: np.ndarray, *, stride: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Back-project the valid pixels of a depth image into the robot frame.

    Args:
        depth: ``(h, w)`` z depth along the optical axis, metres; ``<= 0`` or non-finite
            means no return.
        K: ``(3, 3)`` pinhole intrinsics (pixel centres at integer coordinates).
        robot_from_camera: ``(4, 4)`` rigid transform from the camera frame to the robot frame.
        stride: keep every ``stride``-th row and column (1 = every pixel).

    Returns:
        ``points_robot`` ``(N, 3)`` float32 in metres and ``pixel_index`` ``(N,)`` int64, the
        row-major index ``v * w + u`` of each point's pixel in ``depth``.
    """
    depth = np.asarray(depth)
    K = np.asarray(K, np.float64)
    robot_from_camera = np.asarray(robot_from_camera, np.float64)
    if depth.ndim != 2:
        raise ValueError(f"depth must have shape (h, w), got {depth.shape}")
    if K.shape != (3, 3):
        raise ValueError(f"K must have shape (3, 3), got {K.shape}")
    if robot_from_camera.shape != (4, 4):
        raise ValueError(f"robot_from_camera must have shape (4, 4), got {robot_from_camera.shape}")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    h, w = depth.shape
    # Step 1: the valid pixels (a return, finite), on the stride grid.
    grid = np.zeros((h, w), bool)
    grid[::stride, ::stride] = True
    valid = grid & np.isfinite(depth) & (depth > 0)
    pixel_index = np.flatnonzero(valid).astype(np.int64)
    v, u = np.divmod(pixel_index, w)
    z = depth.reshape(-1)[pixel_index].astype(np.float64)
    # Step 2: camera-frame points z K^-1 (u, v, 1).
    Kinv = np.linalg.inv(K)
    pix = np.stack([u.astype(np.float64), v.astype(np.float64), np.ones_like(z)], axis=1)
    points_cam = (pix @ Kinv.T) * z[:, None]
    # Step 3: into the robot frame.
    points_robot = points_cam @ robot_from_camera[:3, :3].T + robot_from_camera[:3, 3]
    return points_robot.astype(np.float32), pixel_index
