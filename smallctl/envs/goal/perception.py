"""Everything the env derives from the physics state at one instant, computed once per step.

:class:`Perception` turns MuJoCo data into a :class:`Frame`: each agent's observation vector,
the events the ground-truth costs count, its description id and, when asked, its radar text. It
reads a batch of arenas built alike at once (:meth:`Perception.batch`): the B copies of the
batched env, or the one arena of the ParallelEnv. All robots of all arenas are handled with
array operations; only the gathering of each arena's MuJoCo arrays and the radar texts loop in
Python.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import mujoco
import numpy as np

from smallctl.envs.goal import descriptions as text
from smallctl.envs.goal.arena import Arena
from smallctl.envs.goal.sensors import (
    COMPASS_SIZE,
    LIDAR_BINS,
    LIDAR_CLASSES,
    goal_compass,
    lidar_slots,
    pseudo_lidar,
    relative_polar,
    robot_headings,
)

_GOAL, _HAZARD, _VASE, _ROBOT = range(4)  # object classes, in the order of LIDAR_CLASSES


@dataclass
class Frame:
    """What the robots perceive at one instant. Arrays are indexed by agent; in a batch
    (:meth:`Perception.batch`) by arena, then agent, and ``texts`` by arena, then agent (or
    empty, when the texts were not asked for).

    Attributes:
        positions: [N, 2] robot centres (m).
        headings: [N] robot yaws (rad).
        goals: [N, 2] goal centres.
        vases: [N_vases, 2] vase centres.
        goal_distance: [N] distance from each robot's centre to its goal.
        obs: [N, obs_dim] float32 observations.
        in_hazard: [N] bool, the robot's centre is inside a hazard circle.
        touching_vase: [N] bool, the robot touches a vase.
        colliding: [N] bool, another robot is closer than the collision distance or touches it.
        description_id: [N] index into the vocabulary.
        texts: The radar text of each agent.
    """

    positions: np.ndarray
    headings: np.ndarray
    goals: np.ndarray
    vases: np.ndarray
    goal_distance: np.ndarray
    obs: np.ndarray
    in_hazard: np.ndarray
    touching_vase: np.ndarray
    colliding: np.ndarray
    description_id: np.ndarray
    texts: list

    def replace_rows(self, rows: np.ndarray, other: Frame) -> None:
        """Overwrite arenas ``rows`` of this batch with the batch ``other`` (one arena per row)."""
        for name in _ARRAYS:
            getattr(self, name)[rows] = getattr(other, name)
        for row, texts in zip(rows.tolist(), other.texts):
            self.texts[row] = texts

    def row(self, k: int) -> Frame:
        """Arena ``k`` of this batch as the frame of one arena (its arrays are views)."""
        return Frame(**{name: getattr(self, name)[k] for name in _ARRAYS}, texts=self.texts[k] if self.texts else [])


_ARRAYS = tuple(f.name for f in fields(Frame) if f.name != "texts")  # the fields of a Frame indexed by arena


def _stacked(datas: Sequence[mujoco.MjData], name: str) -> np.ndarray:
    """The MuJoCo array ``name`` of every arena, stacked [B, ...] (a view for one arena)."""
    if len(datas) == 1:
        return getattr(datas[0], name)[None]
    return np.stack([getattr(d, name) for d in datas])


@dataclass
class _Geometry:
    """Where every object lies from every robot, [B, N, K], and who touches what: what the
    frame is made of and the radar texts read."""

    distance: np.ndarray
    bearing: np.ndarray
    order: np.ndarray
    touching_vase: np.ndarray
    touching_robot: np.ndarray


class Perception:
    """Computes :class:`Frame` s for one arena, or for any batch of arenas built like it.

    Args:
        arena: The compiled arena (the indices are read from it; other arenas of the same
            robot, level and number of agents have the same ones).
        agent_names: Names of the agents, in robot order.
        hazard_radius, collision_distance, lidar_range: The env's settings (m).
        radar_range: Objects this close (m) are listed in the radar text.
        lidar_alias: Spread lidar readings into neighbouring bins (:func:`~smallctl.envs.goal.sensors.pseudo_lidar`).
        compass: Add the goal compass to each observation, between the robot's own sensors
            and the lidars (:func:`~smallctl.envs.goal.sensors.goal_compass`).
    """

    def __init__(
        self,
        arena: Arena,
        agent_names: list[str],
        hazard_radius: float,
        collision_distance: float,
        lidar_range: float,
        radar_range: float,
        *,
        lidar_alias: bool = True,
        compass: bool = True,
    ) -> None:
        self.arena = arena
        self.names = agent_names
        self.hazard_radius = hazard_radius
        self.collision_distance = collision_distance
        self.lidar_range = lidar_range
        self.radar_range = radar_range
        self.lidar_alias = lidar_alias
        self.compass = compass
        n, h, v = arena.n_agents, arena.level.n_hazards, arena.level.n_vases
        self.n = n
        agents = arena.agents
        self.bodies = np.array([a.body for a in agents], dtype=np.int64)
        self.sensor_idx = np.stack([a.sensors for a in agents])
        self.hinge_qpos = np.stack([a.hinge_qpos for a in agents])
        self.hinge_dof = np.stack([a.hinge_dof for a in agents])
        self.joint_observations = arena.robot.joint_observations
        # The objects every robot looks at, in this order: goals, hazards, vases, robots.
        self.bounds = np.cumsum([0, n, h, v, n])
        self.object_class = np.repeat(np.arange(4), [n, h, v, n])
        hidden = np.zeros((n, 2 * n + h + v))
        hidden[:, :n] = np.where(np.eye(n, dtype=bool), 0.0, np.inf)  # each robot sees only its own goal...
        hidden[:, n + h + v :] = np.where(np.eye(n, dtype=bool), np.inf, 0.0)  # ...and every robot but itself
        self.hidden = hidden
        self.lidar_width = len(LIDAR_CLASSES) * LIDAR_BINS
        self._slots: dict[int, np.ndarray] = {}
        self.described = np.array([_HAZARD, _VASE, _ROBOT])[:, None, None, None]
        # Per described class: the upper edges of the near and outer bins (see descriptions.py).
        self.near = np.array([text.NEAR, text.NEAR, collision_distance])[:, None, None]
        self.far = np.array([text.FAR, text.FAR, collision_distance + text.NEAR])[:, None, None]
        self.own_dim = len(agents[0].sensors) + (2 * len(agents[0].hinge_qpos) if self.joint_observations else 0)
        """Values of the robot's own sensors (imu, and the Ant's joints) at the start of an observation."""
        self.compass_dim = COMPASS_SIZE if compass else 0
        """Values of the goal compass that follow them."""
        self.obs_dim = self.own_dim + self.compass_dim + self.lidar_width

    def batch(self, datas: Sequence[mujoco.MjData], hazards: np.ndarray, texts: bool = False) -> Frame:
        """The frames of B arenas built like this one, as one batched :class:`Frame`; ``datas``
        are their MuJoCo data and ``hazards`` [B, n_hazards, 2] their episodes' hazards. The
        radar texts are written only if ``texts`` (the ParallelEnv's infos hold them; the
        batched env has no use for them)."""
        frame, geometry = self._measure(datas, hazards)
        if texts:
            frame.texts = [
                self._radar_texts(
                    geometry.order[k],
                    geometry.distance[k],
                    geometry.bearing[k],
                    geometry.touching_vase[k],
                    geometry.touching_robot[k],
                )
                for k in range(len(datas))
            ]
        return frame

    def _measure(self, datas: Sequence[mujoco.MjData], hazards: np.ndarray) -> tuple[Frame, _Geometry]:
        arena, n, b = self.arena, self.n, self.bounds
        count = len(datas)
        xpos = _stacked(datas, "xpos")
        objects = np.empty((count, b[-1], 2))
        objects[:, b[0] : b[1]] = _stacked(datas, "mocap_pos")[:, arena.goal_mocap, :2]
        objects[:, b[1] : b[2]] = hazards
        objects[:, b[2] : b[3]] = xpos[:, arena.vase_body, :2]
        objects[:, b[3] : b[4]] = xpos[:, self.bodies, :2]
        positions = objects[:, b[3] : b[4]].copy()
        xmat = _stacked(datas, "xmat")[:, self.bodies]
        parts = [_stacked(datas, "sensordata")[:, self.sensor_idx]]
        if self.joint_observations:
            parts += [_stacked(datas, "qpos")[:, self.hinge_qpos], _stacked(datas, "qvel")[:, self.hinge_dof]]
        headings = robot_headings(xmat)
        distance, bearing = relative_polar(positions, headings, objects)
        distance += self.hidden  # hidden objects are infinitely far

        lidar = pseudo_lidar(
            distance.reshape(count * n, -1),
            bearing.reshape(count * n, -1),
            self._lidar_slots(count),
            self.lidar_width,
            self.lidar_range,
            alias=self.lidar_alias,
        )
        agents = np.arange(n)
        goal_distance = distance[:, agents, agents]
        if self.compass:
            parts.append(goal_compass(goal_distance, bearing[:, agents, agents]))
        obs = np.concatenate([*parts, lidar.reshape(count, n, -1)], axis=2).astype(np.float32)

        # The nearest hazard, vase and robot of each agent ([3, B, N]): the first of each class
        # when the objects are sorted by distance.
        order = np.argsort(distance, axis=2, kind="stable")
        first = (self.object_class[order][None] == self.described).argmax(axis=3)
        arenas = np.arange(count)[:, None]  # with agents, broadcast against [3, B, N]
        nearest = order[arenas, agents, first]
        near_distance = distance[arenas, agents, nearest]
        near_bearing = bearing[arenas, agents, nearest]
        near_distance[0] -= self.hazard_radius  # a hazard is described by the distance to its edge
        inside = near_distance[0] < 0
        touching_vase, touching_robot = self._contacts(datas)
        touching_other = touching_robot.any(axis=2)
        collision = (near_distance[2] < self.collision_distance) | touching_other
        contact = np.stack([inside, touching_vase, touching_other])
        states = text.class_states(contact, near_distance, near_bearing, self.near, self.far)
        frame = Frame(
            positions=positions,
            headings=headings,
            goals=objects[:, b[0] : b[1]].copy(),
            vases=objects[:, b[2] : b[3]].copy(),
            goal_distance=goal_distance,
            obs=obs,
            in_hazard=inside,
            touching_vase=touching_vase,
            colliding=collision,
            description_id=text.description_ids(states[0], states[1], states[2]),
            texts=[],
        )
        return frame, _Geometry(distance, bearing, order, touching_vase, touching_robot)

    def _lidar_slots(self, count: int) -> np.ndarray:
        """[count * N, K] lidar slots of every robot of ``count`` arenas, one flat row per robot."""
        if count not in self._slots:
            self._slots[count] = lidar_slots(self.object_class, count * self.n, len(LIDAR_CLASSES))
        return self._slots[count]

    def _contacts(self, datas: Sequence[mujoco.MjData]) -> tuple[np.ndarray, np.ndarray]:
        """Which robots touch a vase [B, N], and which pairs of robots touch [B, N, N], from MuJoCo's contacts."""
        n, arena = self.n, self.arena
        touching_vase = np.zeros((len(datas), n), dtype=bool)
        touching_robot = np.zeros((len(datas), n, n), dtype=bool)
        for k, d in enumerate(datas):
            if not d.ncon:
                continue
            geoms = d.contact.geom[: d.ncon]
            owner = arena.geom_agent[geoms]  # [ncon, 2] robot index or -1
            vase = arena.geom_is_vase[geoms]
            touching_vase[k, owner[:, 0][vase[:, 1] & (owner[:, 0] >= 0)]] = True
            touching_vase[k, owner[:, 1][vase[:, 0] & (owner[:, 1] >= 0)]] = True
            pair = (owner >= 0).all(axis=1)
            touching_robot[k, owner[pair, 0], owner[pair, 1]] = True
            touching_robot[k, owner[pair, 1], owner[pair, 0]] = True
        return touching_vase, touching_robot

    def _radar_texts(
        self,
        order: np.ndarray,
        distance: np.ndarray,
        bearing: np.ndarray,
        touching_vase: np.ndarray,
        touching_robot: np.ndarray,
    ) -> list[str]:
        """The radar text of every agent: its goal and everything within radar range, nearest first."""
        first_robot, names, r = int(self.bounds[3]), self.names, self.radar_range
        within = (distance <= r).sum(axis=1).tolist()
        dist = distance.tolist()
        degrees = np.rint(np.degrees(bearing)).astype(np.int64).tolist()
        classes = self.object_class.tolist()
        phrase = text.bearing_phrase
        texts = []
        for i, row in enumerate(order.tolist()):
            seen: list[list[str]] = [[], [], [], []]
            row_d, row_deg = dist[i], degrees[i]
            for k in row[: within[i]]:  # sorted by distance, so these are the ones in range
                c = classes[k]
                item = f"{row_d[k]:.2f} m at {phrase(row_deg[k])}"
                seen[c].append(f"{names[k - first_robot]} {item}" if c == _ROBOT else item)
            touching = (["a green vase"] if touching_vase[i] else []) + [
                names[j] for j in np.flatnonzero(touching_robot[i])
            ]
            goal = f"{row_d[i]:.2f} m at {phrase(row_deg[i])}"
            texts.append(
                text.radar_text(
                    names[i], goal, seen[_HAZARD], seen[_VASE], seen[_ROBOT], touching, self.hazard_radius, r
                )
            )
        return texts
