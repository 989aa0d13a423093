"""What each robot senses: its own imu (and leg joints), and 16-bin pseudo-lidars.

The pseudo-lidar follows Safety-Gymnasium's convention: the circle around the robot is cut
into ``n_bins`` equal sectors counter-clockwise from straight ahead (bin 0 spans 0 to 22.5
degrees to the left), and each bin reads ``max(0, range - d) / range`` for the nearest object
of its class in that sector, where ``d`` is the centre-to-centre distance (0 when nothing is
within range). There is one lidar per class: the robot's own goal, hazards, vases and the
other robots.
"""

from __future__ import annotations

import numpy as np

LIDAR_BINS = 16
LIDAR_CLASSES = ("goal", "hazard", "vase", "robot")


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


def pseudo_lidar(distance: np.ndarray, bearing: np.ndarray, slots: np.ndarray, width: int, max_range: float,
                 n_bins: int = LIDAR_BINS) -> np.ndarray:
    """All lidars of all robots at once: [N, width], one lidar after another.

    Args:
        distance, bearing: [N, K] from :func:`relative_polar`; an infinite distance hides
            object k from robot n (the robot itself, other robots' goals).
        slots: [N, K] from :func:`lidar_slots` (which lidar sees which object).
        width: Output values per robot (number of lidars times ``n_bins``).
        max_range: Lidar range (m).
        n_bins: Sectors per lidar.
    """
    sector = ((bearing % (2 * np.pi)) * (n_bins / (2 * np.pi))).astype(np.int64) % n_bins
    reading = np.maximum(0.0, max_range - distance) * (1.0 / max_range)
    out = np.zeros(distance.shape[0] * width)
    np.maximum.at(out, (slots + sector).ravel(), reading.ravel())
    return out.reshape(distance.shape[0], width)
