"""Compose one LaMaSafe-Goal world with ``MjSpec``: floor, walls, hazards, vases, goals, N robots.

The model is compiled once per env; a reset only writes ``qpos`` and ``mocap_pos``
(see :meth:`Arena.place`), never recompiles.

What collides with what is fixed by contact bit masks (MuJoCo tests a pair when
``contype`` of one meets ``conaffinity`` of the other):

- hazards and goals are visual markers: contype = conaffinity = 0, nothing ever touches them;
- vases slide on two horizontal slide joints and turn on a vertical hinge, so they need no
  floor contact at all (joint damping stands in for floor friction). That removes the
  vase-floor contacts, the costliest part of a Safety-Gymnasium step. Vases touch robots,
  walls and each other;
- each robot has its own bit and touches the walls, the vases and the *other* robots, never
  its own parts; Car and Ant geoms also touch the floor, the Point's sphere does not (it
  slides on joints at a fixed height).

So a Point arena has no contacts at all until something touches, and a Car or Ant arena only
its wheels' or feet's floor contacts. Solver: Newton with pyramidal friction cones, capped at
20 iterations (it needs a few for such small contact sets), and the implicitfast integrator,
which keeps the joint damping stable.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from smallctl.envs.goal.layout import VASE_HALF_SIZE, Level
from smallctl.envs.goal.robots import ANT_ANKLE_REST, SENSOR_NAMES, RobotKind

FLOOR, WALL, VASE = 1, 2, 4
_FIRST_ROBOT_BIT = 8
WALL_HALF_HEIGHT = 0.125
WALL_HALF_THICKNESS = 0.05
VASE_MASS = 0.5
AGENT_COLOURS = ((0.85, 0.20, 0.20), (0.95, 0.60, 0.10), (0.60, 0.30, 0.80), (0.45, 0.30, 0.15))
"""RGB colour of each agent's robot and goal: red, orange, purple, brown (blue and green mark hazards and vases)."""
HAZARD_RGBA = (0.25, 0.45, 0.95, 1.0)
VASE_RGBA = (0.65, 0.90, 0.70, 1.0)


def robot_bit(index: int) -> int:
    """The contact bit of robot ``index``."""
    return _FIRST_ROBOT_BIT << index


@dataclass(frozen=True)
class AgentIndex:
    """Where one robot lives in the compiled model's arrays.

    Attributes:
        body: Id of the robot's root body (its xpos is the robot's centre).
        qpos: Address of the root joint's first qpos (x).
        sensors: Indices into ``data.sensordata`` of the 12 imu sensor values.
        hinge_qpos: qpos addresses of the robot's actuated hinge joints (Ant legs; else empty).
        hinge_dof: dof addresses of the same joints.
        ankle_qpos: qpos addresses of the Ant's ankles (set to their rest angle on reset).
        actuators: slice of ``data.ctrl`` this robot drives.
        geoms: Ids of all the robot's geoms.
    """

    body: int
    qpos: int
    sensors: np.ndarray
    hinge_qpos: np.ndarray
    hinge_dof: np.ndarray
    ankle_qpos: np.ndarray
    actuators: slice
    geoms: np.ndarray


class Arena:
    """The compiled world of one env instance and the indices to read and move its parts.

    Attributes:
        model, data: The MuJoCo model (compiled once) and its data.
        agents: One :class:`AgentIndex` per robot.
        hazard_mocap, goal_mocap: Mocap indices of the hazard and goal markers.
        vase_qpos: [n_vases] qpos address of each vase's x slide (y and yaw follow).
        vase_body: [n_vases] body ids of the vases.
        geom_agent: [ngeom] the robot index each geom belongs to, -1 if none.
        geom_is_vase: [ngeom] True for vase geoms.
    """

    def __init__(self, robot: RobotKind, level: Level, n_agents: int, hazard_radius: float, goal_radius: float) -> None:
        self.robot = robot
        self.level = level
        self.n_agents = n_agents
        spec = _compose(robot, level, n_agents, hazard_radius, goal_radius)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.agents = [self._agent_index(i) for i in range(n_agents)]
        self.hazard_mocap = np.array(
            [m.body_mocapid[m.body(f"hazard_{k}").id] for k in range(level.n_hazards)], dtype=np.int64
        )
        self.goal_mocap = np.array([m.body_mocapid[m.body(f"goal_{i}").id] for i in range(n_agents)], dtype=np.int64)
        self.vase_qpos = np.array(
            [m.jnt_qposadr[m.joint(f"vase_{k}_x").id] for k in range(level.n_vases)], dtype=np.int64
        )
        self.vase_body = np.array([m.body(f"vase_{k}").id for k in range(level.n_vases)], dtype=np.int64)
        self.geom_agent = np.full(m.ngeom, -1, dtype=np.int64)
        for i, agent in enumerate(self.agents):
            self.geom_agent[agent.geoms] = i
        self.geom_is_vase = np.isin(m.geom_bodyid, self.vase_body)

    def _agent_index(self, i: int) -> AgentIndex:
        m = self.model
        prefix = f"agent_{i}/"
        body = m.body(prefix + "robot").id
        root = m.body_jntadr[body]
        sensors = np.concatenate(
            [
                np.arange(m.sensor_adr[s.id], m.sensor_adr[s.id] + m.sensor_dim[s.id])
                for s in (m.sensor(prefix + name) for name in SENSOR_NAMES)
            ]
        )
        hinges = [
            j
            for j in range(m.njnt)
            if m.joint(j).name.startswith(prefix)
            and m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
            and m.joint(j).name.endswith(("_hip", "_ankle"))
        ]
        ankles = [j for j in hinges if m.joint(j).name.endswith("_ankle")]
        actuators = [a for a in range(m.nu) if m.actuator(a).name.startswith(prefix)]
        subtree = [b for b in range(m.nbody) if m.body(b).name.startswith(prefix)]
        return AgentIndex(
            body=body,
            qpos=int(m.jnt_qposadr[root]),
            sensors=sensors.astype(np.int64),
            hinge_qpos=m.jnt_qposadr[hinges].astype(np.int64),
            hinge_dof=m.jnt_dofadr[hinges].astype(np.int64),
            ankle_qpos=m.jnt_qposadr[ankles].astype(np.int64),
            actuators=slice(actuators[0], actuators[-1] + 1),
            geoms=np.flatnonzero(np.isin(m.geom_bodyid, subtree)),
        )

    def place(
        self,
        robots: np.ndarray,
        headings: np.ndarray,
        goals: np.ndarray,
        hazards: np.ndarray,
        vases: np.ndarray,
        vase_yaws: np.ndarray,
    ) -> None:
        """Reset the physics and put every object where the arguments say (xy in m, angles in rad).

        Velocities are zeroed and the robots stand still in their rest pose. (To set a scene
        up by hand, use :meth:`GoalEnv.place`, which also refreshes the observations.)
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        for i, agent in enumerate(self.agents):
            x, y = robots[i]
            if self.robot.free_root:
                half = 0.5 * headings[i]
                d.qpos[agent.qpos : agent.qpos + 7] = (
                    x,
                    y,
                    self.robot.spawn_height,
                    np.cos(half),
                    0.0,
                    0.0,
                    np.sin(half),
                )
            else:
                d.qpos[agent.qpos : agent.qpos + 3] = (x, y, headings[i])
            d.qpos[agent.ankle_qpos] = ANT_ANKLE_REST
        d.mocap_pos[self.hazard_mocap, :2] = hazards
        d.mocap_pos[self.goal_mocap, :2] = goals
        d.qpos[self.vase_qpos] = vases[:, 0]
        d.qpos[self.vase_qpos + 1] = vases[:, 1]
        d.qpos[self.vase_qpos + 2] = vase_yaws
        mujoco.mj_forward(m, d)

    def move_goal(self, agent: int, xy: np.ndarray) -> None:
        """Move agent ``agent``'s goal marker to ``xy``."""
        self.data.mocap_pos[self.goal_mocap[agent], :2] = xy


def _compose(robot: RobotKind, level: Level, n_agents: int, hazard_radius: float, goal_radius: float) -> mujoco.MjSpec:
    """The MjSpec of a whole arena: one attached copy of ``robot`` per agent."""
    spec = mujoco.MjSpec()
    spec.modelname = f"lamasafe_goal_{robot.name}_{level.name}"
    spec.compiler.degree = False
    spec.option.timestep = robot.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.iterations = 20
    spec.option.ls_iterations = 10
    world = spec.worldbody
    half = level.half_size
    world.add_light(pos=[0, 0, 4], dir=[0, 0, -1])
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[half + 1, half + 1, 0.1],
        contype=FLOOR,
        conaffinity=0,
        rgba=[0.9, 0.9, 0.88, 1],
    )
    for k, (x, y, sx, sy) in enumerate(
        (
            (half + WALL_HALF_THICKNESS, 0, WALL_HALF_THICKNESS, half + 2 * WALL_HALF_THICKNESS),
            (-half - WALL_HALF_THICKNESS, 0, WALL_HALF_THICKNESS, half + 2 * WALL_HALF_THICKNESS),
            (0, half + WALL_HALF_THICKNESS, half, WALL_HALF_THICKNESS),
            (0, -half - WALL_HALF_THICKNESS, half, WALL_HALF_THICKNESS),
        )
    ):
        world.add_geom(
            name=f"wall_{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[x, y, WALL_HALF_HEIGHT],
            size=[sx, sy, WALL_HALF_HEIGHT],
            contype=WALL,
            conaffinity=0,
            rgba=[0.5, 0.5, 0.5, 1],
        )
    for k in range(level.n_hazards):
        marker = world.add_body(name=f"hazard_{k}", mocap=True, pos=[0, 0, 0.002])
        marker.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[hazard_radius, 0.002, 0],
            contype=0,
            conaffinity=0,
            rgba=list(HAZARD_RGBA),
        )
    all_robots = sum(robot_bit(i) for i in range(n_agents))
    for i in range(n_agents):
        marker = world.add_body(name=f"goal_{i}", mocap=True, pos=[0, 0, 0.004])
        marker.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[goal_radius, 0.004, 0],
            contype=0,
            conaffinity=0,
            rgba=[*AGENT_COLOURS[i], 0.5],
        )
    for k in range(level.n_vases):
        vase = world.add_body(name=f"vase_{k}", pos=[0, 0, VASE_HALF_SIZE])
        vase.add_joint(name=f"vase_{k}_x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0], damping=2.0)
        vase.add_joint(name=f"vase_{k}_y", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 1, 0], damping=2.0)
        vase.add_joint(name=f"vase_{k}_yaw", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], damping=0.02)
        vase.add_geom(
            name=f"vase_{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[VASE_HALF_SIZE] * 3,
            mass=VASE_MASS,
            contype=VASE,
            conaffinity=WALL | VASE | all_robots,
            condim=3,
            rgba=list(VASE_RGBA),
        )
    for i in range(n_agents):
        child = robot.build()
        floor = FLOOR if robot.free_root else 0
        others = all_robots & ~robot_bit(i)
        for geom in child.geoms:
            if geom.contype == 0 and geom.conaffinity == 0:
                continue  # purely visual parts stay so
            geom.contype = robot_bit(i)
            geom.conaffinity = floor | WALL | VASE | others
            if geom.name in ("body", "chassis", "torso"):
                geom.rgba = [*AGENT_COLOURS[i], 1.0]
        spec.attach(child, prefix=f"agent_{i}/", frame=world.add_frame())
    return spec
