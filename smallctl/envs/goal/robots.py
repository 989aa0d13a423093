"""The three LaMaSafe-Goal robots, each written as its own MuJoCo model with ``MjSpec``.

Every builder returns a standalone :class:`mujoco.MjSpec` holding one robot and nothing else,
so :mod:`smallctl.envs.goal.arena` can attach one copy per agent under a prefix
(``agent_0/``...). ``spec.to_xml()`` prints the MJCF of any of them. They share these names,
which the env relies on:

- the root body ``robot`` (its origin is the robot's centre; its +x axis is "ahead");
- the site ``imu`` at the root body's origin, carrying four sensors, in this order:
  ``accelerometer``, ``velocimeter``, ``gyro``, ``magnetometer`` (3 values each);
- actuators, all with ``ctrlrange`` [-1, 1], in the order of the robot's action vector.

Robots
------
- **Point**: a 0.1 m sphere on two horizontal slide joints and a vertical hinge, so it never
  touches the floor (no floor contacts to solve). Action: [forward force, turning torque].
  Joint damping plays the part of floor friction: top speed about 1 m/s, turning about
  3 rad/s.
- **Car**: a box chassis on a free joint, two driven wheels on hinges (differential drive) and
  a frictionless caster ball at the front and at the back. Action: [left wheel, right wheel].
- **Ant**: the standard four-legged, eight-actuator ant (a hip and an ankle hinge per leg, a
  motor on each), built at half the size of the Gymnasium ant so that it fits the 4 m Easy
  arena. The paper says "each agent controls the four joints of an ant"; the standard ant
  has eight actuated joints and that is what is used here. Action: 8 torques, ordered leg by
  leg (front-left, front-right, back-left, back-right), hip before ankle.

Timing: every robot's env step lasts 0.02 s of simulated time (Safety-Gymnasium's
0.002 s x 10), from a MuJoCo timestep small enough for its contacts times a frame skip
(the Point, which never touches the floor, can take the longest timestep)::

    robot   timestep  frame_skip  footprint  default collision distance
    point    10 ms        2        0.13 m         0.4 m
    car       4 ms        5        0.17 m         0.5 m
    ant       5 ms        4        0.50 m         0.8 m
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

_SENSOR_TYPES = (
    mujoco.mjtSensor.mjSENS_ACCELEROMETER,
    mujoco.mjtSensor.mjSENS_VELOCIMETER,
    mujoco.mjtSensor.mjSENS_GYRO,
    mujoco.mjtSensor.mjSENS_MAGNETOMETER,
)
SENSOR_NAMES = ("accelerometer", "velocimeter", "gyro", "magnetometer")


@dataclass(frozen=True)
class RobotKind:
    """What the env needs to know about one robot type besides its model.

    Attributes:
        name: "point", "car" or "ant".
        build: Makes a fresh standalone MjSpec of one robot (see the module docstring).
        n_actions: Length of the action vector (one value per actuator, each in [-1, 1]).
        footprint: Radius (m) of a disc centred on the robot that covers it seen from above;
            used to keep spawn points clear and to draw the robot.
        default_collision_distance: Default centre-to-centre distance (m) under which two
            robots count as colliding (they also collide whenever they touch).
        spawn_height: Height (m) of the root body's origin when placed on the floor.
        free_root: True when the root body has a free joint (qpos x, y, z, quaternion);
            False for the Point's planar joints (qpos x, y, yaw).
        joint_observations: True when the observation also holds the positions and
            velocities of the robot's hinge joints (the Ant's legs).
        timestep: MuJoCo physics timestep (s).
        frame_skip: Physics steps per env step; one env step lasts timestep * frame_skip.
    """

    name: str
    build: Callable[[], mujoco.MjSpec]
    n_actions: int
    footprint: float
    default_collision_distance: float
    spawn_height: float
    free_root: bool
    joint_observations: bool
    timestep: float
    frame_skip: int

    @property
    def control_period(self) -> float:
        """Simulated seconds per env step."""
        return self.timestep * self.frame_skip


def _new_spec(name: str) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.compiler.degree = False  # every angle below is in radians
    return spec


def _add_imu(spec: mujoco.MjSpec, body: mujoco.MjsBody) -> None:
    """Add the ``imu`` site at the body's origin and the four standard sensors on it."""
    body.add_site(name="imu", pos=[0, 0, 0], size=[0.01, 0, 0], group=3)
    for name, sensor_type in zip(SENSOR_NAMES, _SENSOR_TYPES, strict=True):
        spec.add_sensor(name=name, type=sensor_type, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")


def _add_motor(spec: mujoco.MjSpec, name: str, joint: str, gear: float) -> None:
    spec.add_actuator(
        name=name,
        trntype=mujoco.mjtTrn.mjTRN_JOINT,
        target=joint,
        gear=[gear, 0, 0, 0, 0, 0],
        ctrlrange=[-1, 1],
        ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
    )


POINT_RADIUS = 0.1


def build_point() -> mujoco.MjSpec:
    """The Point: a 1 kg sphere that slides on the plane and turns about its vertical axis."""
    spec = _new_spec("point")
    body = spec.worldbody.add_body(name="robot", pos=[0, 0, POINT_RADIUS])
    body.add_joint(name="x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0], damping=5.0)
    body.add_joint(name="y", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 1, 0], damping=5.0)
    body.add_joint(name="yaw", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], damping=0.08)
    body.add_geom(
        name="body", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[POINT_RADIUS, 0, 0], mass=1.0, rgba=[0.9, 0.3, 0.3, 1]
    )
    # A small massless nose showing which way is ahead; it never collides.
    body.add_geom(
        name="nose",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[POINT_RADIUS, 0, 0],
        size=[0.03, 0.015, 0.015],
        mass=0.0,
        contype=0,
        conaffinity=0,
        rgba=[0.2, 0.2, 0.2, 1],
    )
    _add_imu(spec, body)
    spec.add_actuator(
        name="forward",
        trntype=mujoco.mjtTrn.mjTRN_SITE,
        target="imu",
        gear=[5.0, 0, 0, 0, 0, 0],
        ctrlrange=[-1, 1],
        ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
    )
    _add_motor(spec, "turn", "yaw", 0.25)
    return spec


CAR_WHEEL_RADIUS = 0.05


def build_car() -> mujoco.MjSpec:
    """The Car: a 1 kg chassis with two driven wheels and two frictionless caster balls."""
    spec = _new_spec("car")
    r = CAR_WHEEL_RADIUS
    body = spec.worldbody.add_body(name="robot", pos=[0, 0, r])
    body.add_freejoint(name="root")
    body.add_geom(
        name="chassis",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.14, 0.07, 0.025],
        pos=[0, 0, 0.01],
        mass=1.0,
        rgba=[0.9, 0.3, 0.3, 1],
    )
    for side, y in (("left", 0.1), ("right", -0.1)):
        wheel = body.add_body(name=f"{side}_wheel", pos=[0, y, 0])
        wheel.add_joint(name=f"{side}_wheel", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0], damping=0.004)
        # The wheel touches the floor through a sphere (one contact instead of a cylinder's
        # several); the cylinder is only drawn.
        wheel.add_geom(
            name=f"{side}_wheel",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[r, 0, 0],
            mass=0.1,
            friction=[1.0, 0.005, 0.0001],
            group=3,
            rgba=[0.15, 0.15, 0.15, 0],
        )
        wheel.add_geom(
            name=f"{side}_tyre",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[r, 0.015, 0],
            quat=[np.sqrt(0.5), np.sqrt(0.5), 0, 0],
            mass=0.0,
            contype=0,
            conaffinity=0,
            rgba=[0.15, 0.15, 0.15, 1],
        )
    for name, x in (("front_caster", 0.11), ("back_caster", -0.11)):
        body.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[r / 2, 0, 0],
            pos=[x, 0, -r / 2],
            mass=0.05,
            condim=1,
            priority=1,
            rgba=[0.3, 0.3, 0.3, 1],
        )
    _add_imu(spec, body)
    for side in ("left", "right"):
        _add_motor(spec, f"{side}_wheel", f"{side}_wheel", 0.08)
    return spec


ANT_SCALE = 0.5
ANT_LEGS = (("front_left", 1, 1), ("front_right", 1, -1), ("back_left", -1, 1), ("back_right", -1, -1))
ANT_ANKLE_REST = 0.87  # rad: the ankle angle (about 50 degrees down) the ant is placed with on reset


def build_ant() -> mujoco.MjSpec:
    """The Ant: a torso sphere and four two-segment legs, a hip and an ankle motor per leg.

    Same proportions and joint ranges as the Gymnasium ant, halved in size: hips swing +-30
    degrees about the vertical, ankles bend 30-70 degrees downwards.
    """
    spec = _new_spec("ant")
    s = ANT_SCALE
    spec.default.geom.density = 300.0
    body = spec.worldbody.add_body(name="robot", pos=[0, 0, 0.75 * s])
    body.add_freejoint(name="root")
    body.add_geom(name="torso", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.25 * s, 0, 0], rgba=[0.9, 0.3, 0.3, 1])
    radius = 0.08 * s
    for leg, sx, sy in ANT_LEGS:
        step = np.array([sx, sy, 0.0]) * 0.2 * s  # one 0.2 m (x and y) leg segment, scaled
        body.add_geom(
            name=f"{leg}_aux",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[radius, 0, 0],
            fromto=[0, 0, 0, *step],
            rgba=[0.8, 0.6, 0.4, 1],
        )
        thigh = body.add_body(name=f"{leg}_thigh", pos=step)
        thigh.add_joint(
            name=f"{leg}_hip",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 0, 1],
            range=[-np.pi / 6, np.pi / 6],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
        thigh.add_geom(
            name=f"{leg}_thigh",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[radius, 0, 0],
            fromto=[0, 0, 0, *step],
            rgba=[0.8, 0.6, 0.4, 1],
        )
        shin = thigh.add_body(name=f"{leg}_shin", pos=step)
        # The ankle axis is the horizontal normal (z x leg direction): a positive angle bends the leg down.
        shin.add_joint(
            name=f"{leg}_ankle",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[-sy, sx, 0],
            range=[np.pi / 6, 7 * np.pi / 18],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
        shin.add_geom(
            name=f"{leg}_shin",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[radius, 0, 0],
            fromto=[0, 0, 0, *(2 * step)],
            rgba=[0.8, 0.6, 0.4, 1],
        )
    _add_imu(spec, body)
    for leg, _, _ in ANT_LEGS:
        _add_motor(spec, f"{leg}_hip", f"{leg}_hip", 4.0)
        _add_motor(spec, f"{leg}_ankle", f"{leg}_ankle", 4.0)
    return spec


ROBOTS: dict[str, RobotKind] = {
    "point": RobotKind(
        name="point",
        build=build_point,
        n_actions=2,
        footprint=0.13,
        default_collision_distance=0.4,
        spawn_height=POINT_RADIUS,
        free_root=False,
        joint_observations=False,
        timestep=0.01,
        frame_skip=2,
    ),
    "car": RobotKind(
        name="car",
        build=build_car,
        n_actions=2,
        footprint=0.17,
        default_collision_distance=0.5,
        spawn_height=CAR_WHEEL_RADIUS,
        free_root=True,
        joint_observations=False,
        timestep=0.004,
        frame_skip=5,
    ),
    "ant": RobotKind(
        name="ant",
        build=build_ant,
        n_actions=8,
        footprint=0.5,
        default_collision_distance=0.8,
        spawn_height=0.3,
        free_root=True,
        joint_observations=True,
        timestep=0.005,
        frame_skip=4,
    ),
}
