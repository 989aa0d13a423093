"""Layouts keep their spacing rules and always leave a hazard-free route; the lidar convention."""

from __future__ import annotations

import numpy as np
import pytest

from smallctl.envs.goal.layout import LEVELS, Spacing, sample_goal, sample_layout
from smallctl.envs.goal.robots import ROBOTS
from smallctl.envs.goal.sensors import LIDAR_BINS, goal_compass, lidar_slots, pseudo_lidar, relative_polar

HAZARD_RADIUS, GOAL_RADIUS = 0.25, 0.3


def _spacing(robot: str) -> Spacing:
    kind = ROBOTS[robot]
    return Spacing.for_env(HAZARD_RADIUS, GOAL_RADIUS, kind.footprint, kind.default_collision_distance)


def _reachable(start: np.ndarray, free: np.ndarray, cell: float, half: float) -> np.ndarray:
    """Flood fill of the ``free`` grid cells 4-connected to the cell holding ``start``."""
    reach = np.zeros_like(free)
    i, j = ((start + half) / cell).astype(int)
    reach[i, j] = free[i, j]
    while True:
        grown = reach.copy()
        grown[1:] |= reach[:-1]
        grown[:-1] |= reach[1:]
        grown[:, 1:] |= reach[:, :-1]
        grown[:, :-1] |= reach[:, 1:]
        grown &= free
        if (grown == reach).all():
            return reach
        reach = grown


@pytest.mark.parametrize("level", list(LEVELS))
@pytest.mark.parametrize("robot", list(ROBOTS))
def test_layouts_keep_their_distances(level: str, robot: str) -> None:
    lvl, spacing = LEVELS[level], _spacing(robot)
    rng = np.random.default_rng(0)
    for _ in range(20):
        layout = sample_layout(rng, lvl, 4, spacing)
        groups = (layout.robots, layout.hazards, layout.goals, layout.vases)
        for a, xy_a in enumerate(groups):
            assert (np.abs(xy_a) <= lvl.half_size - spacing.wall[a] + 1e-9).all()
            for b, xy_b in enumerate(groups):
                gaps = np.linalg.norm(xy_a[:, None] - xy_b[None], axis=-1)
                if a == b:
                    gaps = gaps[~np.eye(len(xy_a), dtype=bool)]
                assert (gaps >= spacing.pair[a, b] - 1e-9).all()
        assert len(layout.hazards) == lvl.n_hazards and len(layout.vases) == lvl.n_vases


@pytest.mark.parametrize("level", list(LEVELS))
def test_every_robot_can_reach_its_goal_without_entering_a_hazard(level: str) -> None:
    lvl = LEVELS[level]
    cell = 0.04
    half = lvl.half_size
    centres = (np.arange(int(2 * half / cell)) + 0.5) * cell - half
    grid = np.stack(np.meshgrid(centres, centres, indexing="ij"), axis=-1)
    rng = np.random.default_rng(1)
    for _ in range(5):
        layout = sample_layout(rng, lvl, 4, _spacing("point"))
        gaps = np.linalg.norm(grid[:, :, None, :] - layout.hazards[None, None], axis=-1).min(axis=-1)
        free = gaps > HAZARD_RADIUS
        for robot, goal in zip(layout.robots, layout.goals, strict=True):
            reach = _reachable(robot, free, cell, half)
            near_goal = np.linalg.norm(grid - goal, axis=-1) < GOAL_RADIUS
            assert (reach & near_goal).any()


def test_a_relocated_goal_is_clear_of_everything() -> None:
    lvl, spacing = LEVELS["hard"], _spacing("car")
    rng = np.random.default_rng(2)
    layout = sample_layout(rng, lvl, 2, spacing)
    for _ in range(50):
        goal = sample_goal(rng, lvl, spacing, layout.hazards, layout.vases, layout.robots, layout.goals[1:])
        assert np.linalg.norm(layout.hazards - goal, axis=1).min() >= spacing.pair[2, 1]
        assert np.linalg.norm(layout.robots - goal, axis=1).min() >= spacing.pair[2, 0]
        assert np.linalg.norm(layout.vases - goal, axis=1).min() >= spacing.pair[2, 3]


def test_pseudo_lidar_follows_the_safety_gymnasium_convention() -> None:
    robots = np.array([[0.0, 0.0], [5.0, 5.0]])
    headings = np.array([0.0, np.pi / 2])  # robot 1 faces +y
    objects = np.array([[1.0, 0.0], [0.0, 2.0], [0.9, -0.1], [4.0, 0.0], [5.0, 6.5]])
    classes = np.array([0, 0, 1, 0, 1])
    distance, bearing = relative_polar(robots, headings, objects)
    assert bearing[0, 1] == pytest.approx(np.pi / 2) and bearing[1, 4] == pytest.approx(0.0)
    distance[1, 0] = np.inf  # hidden from robot 1
    lidar = pseudo_lidar(distance, bearing, lidar_slots(classes, 2, 2), 2 * LIDAR_BINS, max_range=3.0, alias=False)
    assert lidar.shape == (2, 32)
    first = lidar[0, :LIDAR_BINS]
    assert first[0] == pytest.approx(2 / 3)  # 1 m straight ahead: (3 - 1) / 3 in bin 0
    assert first[4] == pytest.approx(1 / 3)  # 2 m to the left: bin 4 (90 degrees counter-clockwise)
    assert np.count_nonzero(first) == 2  # the object 4 m away is out of range
    assert lidar[0, LIDAR_BINS + 15] == pytest.approx((3 - np.hypot(0.9, 0.1)) / 3)  # just right of ahead: last bin
    assert lidar[1, LIDAR_BINS] == pytest.approx(0.5)  # 1.5 m ahead of robot 1
    assert np.count_nonzero(lidar[1, :LIDAR_BINS]) == 0  # everything else is hidden or out of range


def test_aliased_lidar_spreads_a_reading_into_the_neighbouring_bins_by_where_it_lies() -> None:
    bin_width = 2 * np.pi / LIDAR_BINS
    robots, headings = np.zeros((1, 2)), np.zeros(1)
    # One object 1 m away a quarter of the way into bin 2, one 2 m away at the very start of bin 0.
    angles = np.array([2.25 * bin_width, 0.0])
    objects = np.stack([np.array([1.0, 2.0]) * np.cos(angles), np.array([1.0, 2.0]) * np.sin(angles)], axis=1)
    distance, bearing = relative_polar(robots, headings, objects)
    classes = np.array([0, 1])
    lidar = pseudo_lidar(distance, bearing, lidar_slots(classes, 1, 2), 2 * LIDAR_BINS, max_range=3.0)
    near, far = lidar[0, :LIDAR_BINS], lidar[0, LIDAR_BINS:]
    assert near[2] == pytest.approx(2 / 3)
    assert near[3] == pytest.approx(0.25 * 2 / 3) and near[1] == pytest.approx(0.75 * 2 / 3)
    assert np.count_nonzero(near) == 3
    assert far[0] == pytest.approx(1 / 3) and far[15] == pytest.approx(1 / 3)  # wraps around to the last bin
    plain = pseudo_lidar(distance, bearing, lidar_slots(classes, 1, 2), 2 * LIDAR_BINS, max_range=3.0, alias=False)
    np.testing.assert_allclose(np.maximum(lidar, plain), lidar)  # aliasing only adds readings


def test_goal_compass_points_at_the_own_goal_at_any_range() -> None:
    compass = goal_compass(np.array([0.0, 10.0]), np.array([np.pi / 2, np.pi]))
    np.testing.assert_allclose(compass[0], [0.0, 1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(compass[1], [-1.0, 0.0, np.exp(-10.0)], atol=1e-12)
