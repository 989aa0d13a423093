"""What each robot senses: its own imu (and leg joints), a goal compass and 16-bin pseudo-lidars.

The pseudo-lidar follows Safety-Gymnasium's convention: the circle around the robot is cut
into ``n_bins`` equal sectors counter-clockwise from straight ahead (bin 0 spans 0 to 22.5
degrees to the left), and an object at centre-to-centre distance ``d`` reads
``max(0, range - d) / range`` (0 when it is out of range) in the bin its bearing falls in.
With ``alias`` (Safety-Gymnasium's ``lidar_alias``) the reading also spreads into the two
neighbouring bins in proportion to where the bearing lies inside its bin: at a fraction ``f``
of the way from the bin's start, the next bin reads ``f`` times it and the previous one
``1 - f`` times it, so a small turn changes the lidar smoothly instead of in 22.5-degree
jumps. Every bin keeps the largest reading it gets. There is one lidar per class: the robot's
own goal, hazards, vases and the other robots.

The goal compass (Safety-Gymnasium's ``observe_goal_comp`` and ``observe_goal_dist``) gives
the robot's own goal at any range: the unit vector towards it in the robot's frame and
``exp(-d)`` of its distance.
"""

from __future__ import annotations

import numpy as np

LIDAR_BINS = 16
LIDAR_CLASSES = ("goal", "hazard", "vase", "robot")
COMPASS_SIZE = 3
"""Values of the goal compass: cos and sin of the goal's bearing, exp(-distance)."""


def robot_headings(xmat: np.ndarray) -> np.ndarray:
    """Yaw (rad) of each body from its rotation matrices ``xmat`` [..., 9] (row-major)."""
    return np.arctan2(xmat[..., 3], xmat[..., 0])


def relative_polar(origins: np.ndarray, headings: np.ndarray, objects: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance [..., N, K] and bearing [..., N, K] of K objects [..., K, 2] seen from N robots
    at ``origins`` [..., N, 2] facing ``headings`` [..., N]; leading dimensions are batches.

    Bearings are in radians in the robot's frame, in (-pi, pi]: 0 straight ahead, positive
    to the robot's left.
    """
    offsets = objects[..., None, :, :] - origins[..., :, None, :]
    distance = np.hypot(offsets[..., 0], offsets[..., 1])
    bearing = np.arctan2(offsets[..., 1], offsets[..., 0]) - headings[..., None]
    bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
    return distance, bearing


def lidar_slots(object_class: np.ndarray, n_robots: int, n_classes: int, n_bins: int = LIDAR_BINS) -> np.ndarray:
    """[N, K] index of the first bin of object k's lidar in robot n's flattened lidar output."""
    width = n_classes * n_bins
    return np.arange(n_robots)[:, None] * width + object_class[None, :] * n_bins


def pseudo_lidar(
    distance: np.ndarray,
    bearing: np.ndarray,
    slots: np.ndarray,
    width: int,
    max_range: float,
    n_bins: int = LIDAR_BINS,
    alias: bool = True,
) -> np.ndarray:
    """All lidars of all robots at once: [N, width], one lidar after another.

    Args:
        distance, bearing: [N, K] from :func:`relative_polar`; an infinite distance hides
            object k from robot n (the robot itself, other robots' goals).
        slots: [N, K] from :func:`lidar_slots` (which lidar sees which object).
        width: Output values per robot (number of lidars times ``n_bins``).
        max_range: Lidar range (m).
        n_bins: Sectors per lidar.
        alias: Spread each reading into the neighbouring bins (see the module docstring).
    """
    position = (bearing % (2 * np.pi)) * (n_bins / (2 * np.pi))
    whole = np.floor(position)
    sector = whole.astype(np.int64) % n_bins
    reading = np.maximum(0.0, max_range - distance) * (1.0 / max_range)
    out = np.zeros(distance.shape[0] * width)
    np.maximum.at(out, (slots + sector).ravel(), reading.ravel())
    if alias:
        fraction = position - whole
        np.maximum.at(out, (slots + (sector + 1) % n_bins).ravel(), (fraction * reading).ravel())
        np.maximum.at(out, (slots + (sector - 1) % n_bins).ravel(), ((1.0 - fraction) * reading).ravel())
    return out.reshape(distance.shape[0], width)


def goal_compass(goal_distance: np.ndarray, goal_bearing: np.ndarray) -> np.ndarray:
    """[..., 3] compass of each robot's own goal from its distance and bearing [...]: the unit
    vector towards it in the robot's frame (cos, sin of the bearing) and ``exp(-distance)``."""
    return np.stack([np.cos(goal_bearing), np.sin(goal_bearing), np.exp(-goal_distance)], axis=-1)
