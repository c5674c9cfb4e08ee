"""The furniture-leg detector on synthetic scans (omnideep/navigation/legs.py)."""

import numpy as np
import pytest
from synthetic_world import box_edges, laser_scan

from omnideep.navigation.avoidance import with_laser_obstacles
from omnideep.navigation.legs import LegConfig, leg_gaps, scan_legs
from omnideep.navigation.perception import birdseye_xy

AZ = np.radians(np.linspace(-90.0, 90.0, 181))  # the default rig's scan, 1 deg
MOUNT = 0.16
MAX_RANGE = 8.0
RES, SIZE = 0.05, (120, 120)


def scan(edges) -> np.ndarray:
    return laser_scan(edges, AZ, mount_x=MOUNT, max_range=MAX_RANGE)


WALL = box_edges(3.5, 0.0, 0.2, 8.0)  # the far wall behind everything


def legs_of(edges):
    return scan_legs(scan(edges), AZ, mount_x=MOUNT, max_range=MAX_RANGE)


def test_two_table_legs_are_found_and_the_gap_between_them_is_an_obstacle():
    # The near side of a table 1 m ahead: legs 1.2 m apart, 0.05 m square.
    edges = WALL + box_edges(1.0, -0.6, 0.05, 0.05) + box_edges(1.0, 0.6, 0.05, 0.05)
    legs = legs_of(edges)
    assert len(legs) == 2
    order = np.argsort(legs[:, 1])
    np.testing.assert_allclose(legs[order], [[1.0, -0.6], [1.0, 0.6]], atol=0.04)
    gaps = leg_gaps(legs)
    assert gaps.shape == (1, 2, 2)
    free = np.ones(SIZE, np.float32)
    ranges = scan(edges)
    plain = with_laser_obstacles(free, RES, ranges, AZ, mount_x=MOUNT, max_range=MAX_RANGE)
    marked = with_laser_obstacles(free, RES, ranges, AZ, mount_x=MOUNT, max_range=MAX_RANGE, gaps=gaps)
    x, y = birdseye_xy(SIZE, RES)
    between = (np.abs(x - 1.0) < 0.03) & (np.abs(y) < 0.4)
    assert (plain[between] == 1.0).all()  # the laser alone sees the way between the legs clear
    assert (marked[between] == 0.0).all()  # with the gap, the table's side is closed


def test_a_wall_seen_end_on_is_not_a_leg():
    # A 0.15 m wall running away from the robot, its end 1 m ahead (a door jamb's face).
    edges = WALL + box_edges(1.5, 0.5, 1.0, 0.15) + box_edges(1.0, -0.6, 0.05, 0.05)
    legs = legs_of(edges)
    assert len(legs) == 1
    np.testing.assert_allclose(legs[0], [1.0, -0.6], atol=0.04)
    assert leg_gaps(legs).shape == (0, 2, 2)


def test_a_leg_in_front_of_a_near_surface_is_not_free_standing():
    # A leg pressed against a cabinet face: its neighbours read no farther than it.
    edges = WALL + box_edges(1.2, 0.0, 0.3, 1.0) + box_edges(1.03, 0.0, 0.05, 0.05)
    assert len(legs_of(edges)) == 0


def test_legs_either_side_of_the_robot_or_too_far_apart_are_not_joined():
    either_side = np.array([[0.0, -0.5], [0.0, 0.5]])
    assert leg_gaps(either_side).shape == (0, 2, 2)  # the segment passes through the robot
    ahead = np.array([[1.0, -0.5], [1.0, 0.5]])
    assert leg_gaps(ahead).shape == (1, 2, 2)
    assert leg_gaps(ahead, LegConfig(max_span=0.8)).shape == (0, 2, 2)
    three = np.array([[1.0, -0.5], [1.0, 0.5], [2.0, 0.5]])
    assert leg_gaps(three).shape == (3, 2, 2)


def test_scan_legs_checks_its_input():
    with pytest.raises(ValueError, match=r"\(N,\)"):
        scan_legs(np.ones(3), np.ones(4))
    with pytest.raises(ValueError, match="leg_width"):
        LegConfig(leg_width=0.0)
