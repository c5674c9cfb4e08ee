"""The localisation drive: the mission's route replayed (omnideep.runtime.path_drive)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from omnideep.runtime.path_drive import RouteReplay, net_turns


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
    turned[6, 2] = route[5, 2] + 0.5  # turning on the spot there and back nets to nothing
    assert len(RouteReplay(paused, steps=3).trajectory) == 11
    assert len(RouteReplay(turned, steps=3).trajectory) == 11


def test_replay_keeps_the_net_rotation_of_a_turn_on_the_spot():
    route = _route(6)
    x, y, yaw = route[-1]
    # a look around: one full turn on the spot at 0.16 rad per frame, then a 90 deg turn
    look = [[x, y, yaw + 0.16 * k] for k in range(1, 40)] + [[x, y, yaw + 2 * np.pi]]
    quarter = [[x, y, yaw + 2 * np.pi + 0.15 * k] for k in range(1, 11)]
    on = [[x + 0.05 * k, y, yaw + 2 * np.pi + 1.5] for k in range(1, 4)]
    replay = RouteReplay(np.concatenate([route, look, quarter, on]), steps=3).trajectory
    assert len(replay) == 6 + 10 + 3  # the full turn nets to nothing
    turns = np.diff(np.unwrap(replay[5:16, 2]))
    np.testing.assert_allclose(turns, 0.15, atol=1e-9)  # the quarter turn at its own rate
    np.testing.assert_allclose(replay[5:16, :2], np.tile([x, y], (11, 1)))
    net = net_turns(np.array([[0.0, 0.0, 0.0], [0.003, 0.0, 0.2], [0.006, 0.0, 0.0]]))
    assert len(net) == 3 and net[-1, 0] == pytest.approx(0.006)  # the creep is kept
