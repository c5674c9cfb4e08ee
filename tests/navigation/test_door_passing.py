"""Door passing: visual servoing keeps the posts equiangular; the full traversal goes through."""

from __future__ import annotations

import math

import numpy as np
import pytest
from synthetic_world import World2D

from omnideep.classes import DOOR_STATE
from omnideep.navigation.door_passing import (
    DoorMemory,
    DoorPassingConfig,
    DoorTraversal,
    servo_control,
)
from omnideep.navigation.perception import Percept, door_sightings, panorama_azimuths
from omnideep.sim.odometry import OdometryConfig, sample_motion_model_odometry
from omnideep.sim.robot import PIONEER_RADIUS, unicycle_step, wrap_angle


def test_servo_turns_towards_the_bisector_and_goes_straight_when_equiangular():
    assert servo_control(0.3, -0.3, 0.25, 1.2).w == pytest.approx(0.0, abs=1e-12)
    assert servo_control(0.3, -0.3, 0.25, 1.2).v == pytest.approx(0.25)
    left_heavy = servo_control(0.5, -0.1, 0.25, 1.2)  # door centre to the left
    assert left_heavy.w > 0
    assert servo_control(0.1, -0.5, 0.25, 1.2).w < 0
    behind = servo_control(math.pi - 0.1, math.pi - 0.5, 0.25, 1.2)  # door behind: turn in place
    assert behind.v == 0.0


def test_sightings_from_columns_with_wrap_around():
    az = panorama_azimuths(256)
    prob = np.zeros(256)
    # A door straddling the back (azimuth +-pi) and one at 40-60 deg on the left.
    prob[np.abs(wrap_angle(az - math.pi)) < math.radians(10)] = 1.0
    prob[(az > math.radians(40)) & (az < math.radians(60))] = 0.9
    state = np.where(prob > 0, DOOR_STATE.index("open"), -1)
    s = door_sightings(prob, az, state=state)
    assert len(s) == 2
    side = min(s, key=lambda d: abs(d.centre - math.radians(50)))
    assert side.centre == pytest.approx(math.radians(50), abs=math.radians(1.5))
    assert side.left > side.right and side.state == DOOR_STATE.index("open")
    back = max(s, key=lambda d: abs(d.centre))
    assert abs(wrap_angle(back.centre - math.pi)) < math.radians(1.5)
    assert back.aperture == pytest.approx(math.radians(20), abs=math.radians(3))


def wall_with_door(x0=2.5, x1=3.5, y=1.0, res=0.05):
    rows, cols = int(4 / res), int(6 / res)
    free = np.ones((rows, cols), bool)
    yy = (np.arange(rows) + 0.5) * res
    xx = (np.arange(cols) + 0.5) * res
    wall = np.abs(yy - y) < 0.06
    free[np.ix_(wall, (xx < x0) | (xx > x1))] = False
    return World2D(free, res, np.array([[[x0, y], [x1, y]]]))


@pytest.mark.parametrize(
    "start, lines_up",
    [
        ((2.0, 0.7, 1.2), None),
        ((1.5, 0.9, 0.6), True),
        ((3.9, 0.2, 2.2), None),
        ((3.0, 0.0, 1.57), None),
    ],
)
def test_traversal_goes_through_the_opening(start, lines_up):
    """Off the door's axis with parallax the EKF localises the door and the robot lines up on
    its normal first; nearly head-on (little parallax) it servos straight through."""
    world = wall_with_door(y=2.0)  # posts at (2.5, 2) and (3.5, 2)
    phases = set()
    rng = np.random.default_rng(0)
    true = np.array(start, float)
    odom = true.copy()
    stage = DoorTraversal(bearing=None)
    crossing = None
    out = None
    for k in range(300):
        percept = Percept(
            time=0.2 * k,
            odometry=odom,
            free=world.birdseye(true),
            resolution=world.resolution,
            door_prob=world.door_columns(true, noise=math.radians(0.5), rng=rng),
            door_azimuth=panorama_azimuths(256),
        )
        out = stage.step(percept)
        phases.add(stage.phase)
        if out.done:
            break
        prev = true.copy()
        # Integrate at 20 Hz between frames (commands held), the odometry drifts.
        for _ in range(4):
            true = unicycle_step(true, out.command.v, out.command.w, 0.05)
        odom = sample_motion_model_odometry(odom, prev, true, OdometryConfig(), rng)
        if prev[1] < 2.0 <= true[1]:
            crossing = true[0]
    assert out is not None and out.done and not out.failed, out
    assert crossing is not None, "the robot never crossed the door line"
    # The footprint passed between the posts.
    assert 2.5 + PIONEER_RADIUS < crossing < 3.5 - PIONEER_RADIUS
    assert true[1] > 2.5
    assert {"servo", "exit"} <= phases
    if lines_up:
        assert "approach" in phases


def test_closed_door_fails_once_seen_closed_for_closed_frames():
    az = panorama_azimuths(256)
    prob = np.where(np.abs(az) < 0.2, 1.0, 0.0)

    def percept(name: str) -> Percept:
        state = np.where(prob > 0, DOOR_STATE.index(name), -1)
        return Percept(
            time=0.0,
            odometry=np.zeros(3),
            free=np.ones((10, 10)),
            door_prob=prob,
            door_azimuth=az,
            door_state=state,
        )

    stage = DoorTraversal(bearing=0.0)  # closed_frames = 3
    stage.reset()
    for _ in range(2):  # closed twice, then open: one frame's answer does not fail it
        out = stage.step(percept("closed"))
        assert not out.done and out.command.v == 0.0 and out.command.w == 0.0
    assert not stage.step(percept("open")).done
    outs = [stage.step(percept("closed")) for _ in range(3)]
    assert not any(o.done for o in outs[:2]) and all(o.command.v == 0.0 for o in outs)
    assert outs[2].done and outs[2].failed and "closed" in outs[2].message


@pytest.mark.parametrize("beyond", [None, 0.75])
def test_traversal_ends_past_the_door_even_if_a_door_stays_in_view(beyond):
    """Out of a room, the door across the corridor stays ahead of the robot: the traversal
    ends once odometry puts the robot past the door it servoed through (its range from the
    aperture and the width prior), not in the next room; with ``exit_beyond``, that far
    beyond the door line."""
    az = panorama_azimuths(256)
    aperture = math.radians(60.0)  # > servo_aperture: servoed head-on, without the EKF
    prob = np.where(np.abs(az) < aperture / 2, 1.0, 0.0)
    state = np.where(prob > 0, DOOR_STATE.index("open"), -1)
    stage = DoorTraversal(bearing=None, config=DoorPassingConfig(exit_beyond=beyond))
    stage.reset()
    c = stage.config
    door_range = c.ekf.width_prior / 2 / math.tan(aperture / 2)
    x, out, travelled_at_exit = 0.0, None, None
    past = []  # (beyond the door line, past_opening) on the exit's frames
    for k in range(200):
        percept = Percept(
            time=0.2 * k,
            odometry=np.array([x, 0.0, 0.0]),
            free=np.ones((10, 10)),
            door_prob=prob,
            door_azimuth=az,
            door_state=state,
        )
        was_exit = stage.phase == "exit"
        out = stage.step(percept)
        if was_exit:
            past.append((x - door_range, stage.past_opening))
        elif stage.phase != "exit":
            assert not stage.past_opening
        if stage.phase == "exit" and travelled_at_exit is None:
            travelled_at_exit = x
        if out.done:
            break
        x += out.command.v * 0.2
    assert out is not None and out.done and not out.failed
    assert travelled_at_exit == pytest.approx(door_range + c.exit_past, abs=0.06)
    # The exit is clear of the opening once exit_clear beyond the door line, not before.
    assert past and all(p == (b >= c.exit_clear) for b, p in past)
    assert {p for _, p in past} == {True, False}
    if beyond is None:
        assert x == pytest.approx(door_range + c.exit_past + c.exit_distance, abs=0.1)
    else:
        assert x == pytest.approx(door_range + beyond, abs=0.1)
        assert "beyond" in out.message


def _drive_traversal(world, stage, start, frames=300, blind_door_within=0.0, seed=0):
    """Run one door-passing stage in ``world`` (noisy odometry, 5 Hz); the door columns
    drop out within ``blind_door_within`` metres of any door's centre. Returns the last
    output, the true pose and where the robot's centre crossed each door line (world x or
    y, keyed by door index)."""
    rng = np.random.default_rng(seed)
    true = np.array(start, float)
    odom = true.copy()
    out = None
    path = [true.copy()]
    for k in range(frames):
        prob = world.door_columns(true, noise=math.radians(0.5), rng=rng)
        centres = world.posts.mean(axis=1)
        if blind_door_within and np.min(np.hypot(*(centres - true[:2]).T)) < blind_door_within:
            prob = np.zeros_like(prob)
        percept = Percept(
            time=0.2 * k,
            odometry=odom,
            free=world.birdseye(true),
            resolution=world.resolution,
            door_prob=prob,
            door_azimuth=panorama_azimuths(256),
        )
        out = stage.step(percept)
        if out.done:
            break
        prev = true.copy()
        for _ in range(4):
            true = unicycle_step(true, out.command.v, out.command.w, 0.05)
        odom = sample_motion_model_odometry(odom, prev, true, OdometryConfig(), rng)
        path.append(true.copy())
    return out, true, np.array(path)


def test_door_columns_dropping_out_at_close_range_are_held_by_the_ekf():
    """The model's door columns vanish within 1.3 m of the door: once localised, the EKF's
    prediction (odometry only) stands in for them and the robot still goes through the
    opening; without the hold (``hold_frames=1``) the traversal fails, "lost the door"."""
    world = wall_with_door(y=2.0)  # posts at (2.5, 2) and (3.5, 2)
    start = (1.5, 0.6, 0.9)
    # Localised on the way (as "until a door" hands its EKF over), 0.1 m and 3 deg off.
    known = np.array([3.1, 1.95, math.pi / 2 + math.radians(3.0)])
    memory = DoorMemory()
    stage = DoorTraversal(bearing=None, memory=memory)
    stage.ekf.start_from(np.array(start), known, 1.0)
    out, true, path = _drive_traversal(world, stage, start, blind_door_within=1.3)
    assert out is not None and out.done and not out.failed, out
    crossing = path[np.argmax(path[:, 1] >= 2.0)]
    assert path[-1, 1] > 2.5
    assert 2.5 + PIONEER_RADIUS < crossing[0] < 3.5 - PIONEER_RADIUS
    # The traversal remembered the door it went through (centre, and the normal it crossed).
    assert memory.door is not None
    assert np.hypot(memory.door[0] - 3.0, memory.door[1] - 2.0) < 0.25
    assert abs(wrap_angle(memory.door[2] - math.pi / 2)) < math.radians(20)
    strict = DoorTraversal(bearing=None, config=DoorPassingConfig(hold_frames=1))
    strict.ekf.start_from(np.array(start), known, 1.0)
    out, _, _ = _drive_traversal(world, strict, start, blind_door_within=1.3)
    assert out is not None and out.failed and "lost the door" in out.message


def room_with_two_doors(res=0.05):
    """A room (x 0.5..6, y 3.1..7) entered from a corridor (y 1..3) by door A (x 3..4 on its
    south wall) with a second, interior door B on its east wall (y 4.5..5.5) into another room
    (x 6.2..10)."""
    rows, cols = int(8 / res), int(10.5 / res)
    x = (np.arange(cols) + 0.5) * res
    y = (np.arange(rows) + 0.5) * res
    X, Y = np.meshgrid(x, y)
    free = (
        ((Y > 1.0) & (Y < 3.0) & (X > 0.2) & (X < 10.3))
        | ((X > 0.5) & (X < 6.0) & (Y > 3.12) & (Y < 7.0))
        | ((X > 6.2) & (X < 10.0) & (Y > 3.12) & (Y < 7.0))
        | ((X > 3.0) & (X < 4.0) & (Y >= 2.9) & (Y <= 3.2))
        | ((X >= 5.9) & (X <= 6.3) & (Y > 4.5) & (Y < 5.5))
    )
    posts = np.array([[[3.0, 3.06], [4.0, 3.06]], [[6.1, 4.5], [6.1, 5.5]]])
    return World2D(free, res, posts)


@pytest.mark.parametrize("back", [True, False])
def test_going_back_through_the_door_the_robot_came_in_by(back):
    """Inside a room facing its interior door B (nearer and wider in view), "back" through the
    remembered door A leaves the room into the corridor; the most probable door in view
    (no memory) is B, into the next room."""
    world = room_with_two_doors()
    memory = DoorMemory()
    memory.record(np.array([3.5, 3.06, math.pi / 2]), 1.0)  # A, crossed northwards
    stage = DoorTraversal(bearing=None, memory=memory if back else None, back=back)
    out, true, path = _drive_traversal(world, stage, (4.8, 4.6, 0.0), frames=400)
    assert out is not None and out.done and not out.failed, out
    if back:
        assert true[1] < 3.0  # in the corridor
        crossing = path[np.argmax(path[:, 1] < 3.06)]
        assert 3.0 + PIONEER_RADIUS < crossing[0] < 4.0 - PIONEER_RADIUS
    else:
        assert true[0] > 6.1  # through B, in the next room


def test_posts_lost_while_turned_away_in_the_doorway_do_not_end_the_traversal():
    """Servoing head-on without the EKF, the posts drop out of view: straight on and through
    when the robot still faces the door; turned 90 deg away (obstacle avoidance in the
    doorway) it turns back towards the door instead of "leaving the doorway" the wrong way."""
    az = panorama_azimuths(256)
    prob = np.where(np.abs(az) < math.radians(30.0), 1.0, 0.0)  # 60 deg > servo_aperture
    nothing = np.zeros(256)

    def run(yaw_after):
        stage = DoorTraversal(bearing=None)
        stage.reset()
        stage.step(Percept(time=0.0, odometry=np.zeros(3), door_prob=prob, door_azimuth=az))
        assert stage.phase == "servo"
        outs = [
            stage.step(
                Percept(
                    time=0.2 * k,
                    odometry=np.array([0.05 * k, 0.0, yaw_after]),
                    door_prob=nothing,
                    door_azimuth=az,
                )
            )
            for k in range(1, 4)
        ]
        return stage, outs

    stage, outs = run(0.0)
    assert stage.phase == "exit" and outs[-1].command.v > 0
    stage, outs = run(math.pi / 2)
    assert stage.phase == "servo" and not any(o.done for o in outs)
    assert outs[-1].command.v == 0.0 and outs[-1].command.w < 0  # back towards the door


def _door_columns(left: float, right: float, az: np.ndarray) -> np.ndarray:
    return np.where((az <= left) & (az >= right), 1.0, 0.0)


def test_near_the_door_line_the_robot_steers_along_the_ekf_normal_not_the_bisector():
    """0.4 m before the line of a door the EKF knows, the posts stand almost beside the
    robot: an uneven sighting (left post at 80 deg, right at -40 deg) puts their bisector
    20 deg to the left. Steering by it turned the robot off the way through (and
    :meth:`DoorTraversal._facing` back, on the spot); along the normal it goes straight on."""
    az = panorama_azimuths(256)
    door = np.array([0.4, 0.0, 0.0])  # door frame in odometry: its line 0.4 m ahead
    post = math.atan2(0.5, 0.4)  # a 1 m door: posts at +-51 deg
    for normal_range, turns_left in ((DoorPassingConfig().normal_range, False), (0.0, True)):
        stage = DoorTraversal(bearing=None, config=DoorPassingConfig(normal_range=normal_range))
        stage.ekf.start_from(np.zeros(3), door, 1.0)
        first = stage.step(Percept(time=0.0, odometry=np.zeros(3), door_prob=_door_columns(post, -post, az), door_azimuth=az))
        assert stage.phase == "servo", first
        out = stage.step(
            Percept(time=0.2, odometry=np.array([0.02, 0.0, 0.0]),
                    door_prob=_door_columns(math.radians(80), math.radians(-40), az), door_azimuth=az)
        )
        if turns_left:  # the bisector's servo
            assert out.command.w > 0.3, out
        else:
            assert abs(out.command.w) < 0.05 and out.command.v > 0.2, out
            assert "normal" in out.message


def test_the_remembered_door_is_not_pulled_by_the_posts_seen_from_inside_the_room():
    """Going back through a remembered door, the EKF starts from it and runs on odometry: a
    sighting wider than the door does not move it (tuning buildings 20097, 20100, 20146 and
    20166 had it 0.6-0.8 m along the normal, and the exit ended across the corridor)."""
    az = panorama_azimuths(256)
    memory = DoorMemory()
    memory.record(np.array([1.0, 0.0, math.pi]), 1.0)  # crossed towards -x on the way in
    stage = DoorTraversal(bearing=None, memory=memory, back=True)
    stage.reset()
    at = np.array([0.0, 0.4, 0.0])  # 0.4 m off the normal: turns to the door first
    wide = _door_columns(math.radians(30), math.radians(-70), az)  # true: 6 and -42 deg
    for k in range(10):
        stage.step(Percept(time=0.2 * k, odometry=at, door_prob=wide, door_azimuth=az))
    assert stage.phase in ("rotate", "servo") and stage.ekf.initialized
    door = stage.ekf.door_in_odom(at)
    assert np.allclose(door[:2], [1.0, 0.0], atol=0.02)
    assert abs(wrap_angle(door[2])) < 0.02
