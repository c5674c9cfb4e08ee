"""The localisation drive: the mission's route replayed (omnideep.runtime.path_drive)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from omnideep.runtime.path_drive import RouteReplay


def _route(n: int = 61) -> np.ndarray:
    x = np.linspace(0.0, 6.0, n)
    return np.stack([x, np.zeros(n), np.zeros(n)], axis=1)


def test_replay_plays_the_recorded_poses_and_holds_the_last():
    route = _route()
    replay = RouteReplay(route, steps=5)
    replay.index = 57
    poses = np.array([replay.advance() for _ in range(5)])
    np.testing.assert_allclose(poses, route[[58, 59, 60, 60, 60]])


def test_start_is_a_mapped_frame_with_the_drive_still_ahead():
    route = _route()
    replay = RouteReplay(route, steps=20)
    rng = np.random.default_rng(0)
    starts = [replay.start(rng, mapped=lambda xy: xy[:, 0] > 3.0) for _ in range(50)]
    for pose in starts:
        assert pose[0] > 3.0
    assert max(p[0] for p in starts) <= route[60 - 20, 0] + 1e-9  # 20 frames left after it
    # a route too short for the drive still starts (and then holds its end)
    assert RouteReplay(route[:3], steps=20).start(rng) is not None


def test_replay_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        RouteReplay(np.zeros((4, 2)), steps=5)


def test_the_kidnapper_carries_the_robot_at_least_the_minimum_distance_along_the_route():
    from omnideep.runtime.loop import _kidnap_pose

    route = _route()
    replay = RouteReplay(route, steps=10)
    world = SimpleNamespace(rng=np.random.default_rng(3))
    here = np.array([1.0, 0.0, 0.0])
    for _ in range(20):
        pose = _kidnap_pose(world, here, None, replay, min_distance=2.0, remaining=10)
        assert abs(pose[0] - here[0]) >= 2.0
        np.testing.assert_allclose(replay.trajectory[replay.index], pose)  # the replay goes on from there


def test_replay_drops_the_frames_the_robot_stood_still():
    route = _route(11)
    paused = np.concatenate([route[:5], np.repeat(route[5:6], 4, axis=0), route[6:]])
    turned = paused.copy()
    turned[6, 2] = 0.5  # turning on the spot (there and back) is motion: two frames kept
    assert len(RouteReplay(paused, steps=3).trajectory) == 11
    assert len(RouteReplay(turned, steps=3).trajectory) == 13
