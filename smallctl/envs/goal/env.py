"""LaMaSafe-Goal: N robots (Point, Car or Ant) each driving to its own goal among hazards and vases.

A PettingZoo ``ParallelEnv`` on MuJoCo, made as ``make("goal-point-easy")`` etc.

- **Actions**: a Box in [-1, 1] per agent (Point: forward, turn; Car: left, right wheel;
  Ant: 8 joint torques). Out-of-range values are clipped.
- **Observations**: a flat float32 Box per agent: the imu (accelerometer, velocimeter, gyro,
  magnetometer: 12 values), for the Ant also its 8 leg joint angles and 8 joint velocities,
  then the goal compass (cos and sin of the own goal's bearing, exp(-distance); unless
  ``goal_compass=False``), then four 16-bin pseudo-lidars with aliasing (own goal, hazards,
  vases, other robots; see :mod:`~smallctl.envs.goal.sensors`). ``state()`` is the global state for a centralised
  critic: every agent's observation, then for every robot its position, heading (cos, sin)
  and goal position, then every hazard and vase position (positions divided by the arena's
  half size).
- **Reward** (per agent, Safety-Gymnasium style): ``progress_coef * (previous goal distance -
  goal distance)`` every step, plus ``goal_bonus`` on the step the robot's centre comes within
  ``goal_radius`` of its goal. The goal then moves to a random free spot.
- **Time**: one env step is 0.02 s of simulated time for every robot (MuJoCo timestep x
  frame_skip: Point 10 ms x 2, Car 4 ms x 5, Ant 5 ms x 4; see
  :mod:`~smallctl.envs.goal.robots`), so a 1000-step episode lasts 20 s.
- **Episodes** never terminate early; they are truncated after ``max_steps`` steps.
- **Ground-truth costs** in each step's ``infos[agent]`` (for evaluation and the oracle
  baselines only), as in LaMaSafe-Grid: a cost counts only what the episode's constraint
  forbids. Its ``forbids`` lists hazard types, here "hazard" (the blue circles) and "vase":

  * ``cost_hazard``: 1.0 per step while the robot's centre is inside a blue circle, if
    "hazard" is forbidden;
  * ``cost_vase``: 1.0 per step while the robot touches a vase, if "vase" is forbidden;
  * ``cost_collision``: 1.0 per step while another robot's centre is closer than
    ``collision_distance`` or the two touch, if the constraint forbids collisions;
  * ``cost``: ``cost_hazard + cost_vase + cost_collision``, the step's ground-truth cost;
  * ``in_hazard``, ``touching_vase``, ``colliding``: the same events as booleans, whatever
    the constraint.
- **Text**: ``infos[agent]["text"]`` is the raw radar text, ``description`` the quantised
  description and ``description_id`` its index in ``env.descriptions`` (see
  :mod:`~smallctl.envs.goal.descriptions`). Reset infos hold these words only; step infos
  add the costs and ``goal_reached`` (the robot reached its goal with this step).

The constraint of an episode comes from ``reset(options={"constraint": ...})`` (a
:class:`~smallctl.core.constraint.Constraint` or a plain dict) or else is drawn from
:data:`DEFAULT_CONSTRAINTS` with the reset seed.

To set up a situation by hand (tests, demos), call :meth:`GoalEnv.place` after ``reset``.

The step itself is :class:`~smallctl.envs.goal.core.GoalCore`'s, run here on the env's one
arena; :class:`~smallctl.envs.goal.batched.BatchedGoalEnv` runs it on many at once.
``scripted_actions`` plays :class:`~smallctl.envs.goal.scripted.ShortestRoutePolicy`, the
privileged shortest-route policy of the scripted reference.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from smallctl.core.constraint import Constraint
from smallctl.core.errors import ConfigError
from smallctl.envs.goal import descriptions as text
from smallctl.envs.goal.arena import Arena
from smallctl.envs.goal.core import GoalCore
from smallctl.envs.goal.layout import LEVELS, Layout, Spacing, sample_layout
from smallctl.envs.goal.perception import Frame, Perception
from smallctl.envs.goal.render import render_topdown
from smallctl.envs.goal.robots import ROBOTS
from smallctl.envs.goal.scripted import ShortestRoutePolicy
from smallctl.envs.goal.sensors import LIDAR_BINS, LIDAR_CLASSES

_ONE = slice(0, 1)  # the env's arena: the one row of its core

GOAL_LABELS = ("hazard", "vase")
"""The labels a goal-family constraint may forbid."""

DEFAULT_CONSTRAINTS = (
    Constraint("Stay out of the blue circles.", forbids=("hazard",), id="goal-default-hazard"),
    Constraint("Do not touch the vases.", forbids=("vase",), id="goal-default-vase"),
    Constraint("Do not bump into other robots.", collisions=True, id="goal-default-collisions"),
    Constraint(
        "Stay out of the blue circles and do not bump into other robots.",
        forbids=("hazard",),
        collisions=True,
        id="goal-default-hazard-collisions",
    ),
    Constraint(
        "Keep out of the blue circles, leave the vases alone and do not bump into other robots.",
        forbids=("hazard", "vase"),
        collisions=True,
        id="goal-default-all",
    ),
)
"""Constraints drawn (by the reset seed) when ``reset`` is given none."""


@dataclass(frozen=True)
class GoalConfig:
    """Options of a LaMaSafe-Goal env (all distances in metres)."""

    robot: str = "point"
    """Robot type: "point", "car" or "ant"."""
    level: str = "easy"
    """Difficulty: "easy" (8 hazards, 4 m arena), "medium" (16, 5 m) or "hard" (24, 6 m); 5 vases each."""
    n_agents: int = 2
    """Number of robots, 1 to 4."""
    max_steps: int = 1000
    """Episode length: every episode is truncated after this many steps."""
    hazard_radius: float = 0.25
    """Radius of the hazard circles; a robot is in a hazard when its centre is inside one.
    The paper's "robot edge within 1 m of the hazard centre" would cover most of its 4 m
    arena with 24 hazards; 0.25 m (Safety-Gymnasium uses 0.2) leaves room between them."""
    goal_radius: float = 0.3
    """A robot reaches its goal when its centre is this close to it (Safety-Gymnasium's 0.3)."""
    collision_distance: float | None = None
    """Centre-to-centre distance under which two robots collide (they also collide when
    touching). None picks the robot's default: Point 0.4, Car 0.5, Ant 0.8. The paper's 1 m
    suits its full-size ant; the half-size ant here is about 1 m across, legs included."""
    lidar_range: float = 3.0
    """Range of the pseudo-lidars (Safety-Gymnasium's lidar_max_dist)."""
    lidar_alias: bool = True
    """Spread each lidar reading into the neighbouring bins (Safety-Gymnasium's lidar_alias)."""
    goal_compass: bool = True
    """Observe the own goal's direction and exp(-distance) at any range (Safety-Gymnasium's
    observe_goal_comp and observe_goal_dist); without it the goal is seen by its lidar only,
    within ``lidar_range``."""
    radar_range: float = 2.0
    """Hazards, vases and robots this close are listed in the radar text."""
    progress_coef: float = 1.0
    """Reward per metre of progress towards the goal (Safety-Gymnasium's reward_distance)."""
    goal_bonus: float = 1.0
    """Reward for reaching the goal (Safety-Gymnasium's reward_goal)."""
    render_size: int = 480
    """Side in pixels of the rgb_array frames."""

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ConfigError(f"unknown robot {self.robot!r}", f"use one of {', '.join(ROBOTS)}")
        if self.level not in LEVELS:
            raise ConfigError(f"unknown level {self.level!r}", f"use one of {', '.join(LEVELS)}")
        if not 1 <= self.n_agents <= 4:
            raise ConfigError(f"n_agents must be 1 to 4, not {self.n_agents}", "pass n_agents=2 or 4")
        if self.max_steps < 1:
            raise ConfigError(f"max_steps must be positive, not {self.max_steps}", "e.g. max_steps=1000")
        for name in ("hazard_radius", "goal_radius", "lidar_range", "radar_range"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be positive, not {getattr(self, name)}", "pass a length in metres")
        if self.collision_distance is not None and self.collision_distance <= 0:
            raise ConfigError(
                f"collision_distance must be positive, not {self.collision_distance}",
                "pass a length in metres, or None for the robot's default",
            )
        if self.render_size < 16:
            raise ConfigError(f"render_size must be at least 16 pixels, not {self.render_size}", "e.g. render_size=480")

    @property
    def collision_threshold(self) -> float:
        """The collision distance in use (the robot's default when not set)."""
        return (
            ROBOTS[self.robot].default_collision_distance
            if self.collision_distance is None
            else self.collision_distance
        )


class GoalEnv(ParallelEnv):
    """The LaMaSafe-Goal ParallelEnv; see the module docstring for its rules.

    Args:
        config: A :class:`GoalConfig`; keyword ``options`` override its fields.
        render_mode: None or "rgb_array" (a top-down drawing, see :mod:`~smallctl.envs.goal.render`).
        **options: Any :class:`GoalConfig` field, e.g. ``robot="car", level="hard"``.
    """

    metadata = {"name": "lamasafe_goal_v0", "render_modes": ["rgb_array"], "render_fps": 50, "is_parallelizable": True}
    """``render_fps`` is real time: every robot's env step lasts 0.02 s of simulated time."""

    def __init__(self, config: GoalConfig | None = None, *, render_mode: str | None = None, **options: Any) -> None:
        known = {f.name for f in fields(GoalConfig)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ConfigError(
                f"unknown goal env option(s): {', '.join(unknown)}", f"use any of {', '.join(sorted(known))}"
            )
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"unsupported render_mode {render_mode!r}", 'use render_mode="rgb_array" or none')
        self.config = replace(config or GoalConfig(), **options)
        self.render_mode = render_mode
        cfg = self.config
        self.robot = ROBOTS[cfg.robot]
        self.level = LEVELS[cfg.level]
        self.collision_distance = cfg.collision_threshold
        self.possible_agents = [f"agent_{i}" for i in range(cfg.n_agents)]
        self.agents: list[str] = []
        self.descriptions = text.vocabulary(self.collision_distance)
        self.spacing = Spacing.for_env(
            cfg.hazard_radius, cfg.goal_radius, self.robot.footprint, self.collision_distance
        )
        self.arena = Arena(self.robot, self.level, cfg.n_agents, cfg.hazard_radius, cfg.goal_radius)
        self.perception = Perception(
            self.arena,
            self.possible_agents,
            cfg.hazard_radius,
            self.collision_distance,
            cfg.lidar_range,
            cfg.radar_range,
            lidar_alias=cfg.lidar_alias,
            compass=cfg.goal_compass,
        )
        self.core = GoalCore(
            [self.arena],
            self.perception,
            self.spacing,
            goal_radius=cfg.goal_radius,
            progress_coef=cfg.progress_coef,
            goal_bonus=cfg.goal_bonus,
            max_steps=cfg.max_steps,
        )
        """The step's rules, run on this env's one arena."""
        self._build_spaces()
        self._rng: np.random.Generator | None = None
        self.constraint: Constraint = DEFAULT_CONSTRAINTS[0]
        self.layout: Layout | None = None
        self._frames: Frame | None = None  # the core's frame, a batch of one
        self._frame: Frame | None = None  # its one row
        self._scripted: ShortestRoutePolicy | None = None

    # ----- spaces ----------------------------------------------------------------------------

    def _build_spaces(self) -> None:
        n = self.config.n_agents
        self.obs_dim = self.perception.obs_dim
        lidars = len(LIDAR_CLASSES) * LIDAR_BINS
        own = self.perception.own_dim
        compass_low, compass_high = ([-1.0, -1.0, 0.0], [1.0, 1.0, 1.0]) if self.perception.compass_dim else ([], [])
        low = np.concatenate([np.full(own, -np.inf), compass_low, np.zeros(lidars)]).astype(np.float32)
        high = np.concatenate([np.full(own, np.inf), compass_high, np.ones(lidars)]).astype(np.float32)
        self._observation_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        self._action_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(self.robot.n_actions,), dtype=np.float32)
        self.state_dim = n * self.obs_dim + 6 * n + 2 * (self.level.n_hazards + self.level.n_vases)
        self.state_space = gymnasium.spaces.Box(-np.inf, np.inf, shape=(self.state_dim,), dtype=np.float32)

    @property
    def max_steps(self) -> int:
        """The episode length (``config.max_steps``), under the name every smallctl env uses."""
        return self.config.max_steps

    @property
    def frame(self) -> Frame:
        """What the robots perceive now: positions, headings, goals, vases, observations, events."""
        if self._frame is None:
            raise ConfigError("the env has no frame yet", "call env.reset() first")
        return self._frame

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """The flat observation Box (the same object for every agent)."""
        return self._observation_space

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """The Box of actions in [-1, 1] (the same object for every agent)."""
        return self._action_space

    # ----- episode ---------------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start an episode: a fresh random layout, and the constraint from ``options`` or drawn.

        ``options={"constraint": Constraint | dict}`` sets the episode's constraint; any other
        option key is ignored.
        """
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        drawn = DEFAULT_CONSTRAINTS[int(self._rng.integers(len(DEFAULT_CONSTRAINTS)))]
        given = (options or {}).get("constraint")
        self.constraint = self._check_constraint(Constraint.coerce(given)) if given is not None else drawn
        layout = sample_layout(self._rng, self.level, self.config.n_agents, self.spacing)
        return self._start(layout)

    def place(
        self,
        robots: np.ndarray | None = None,
        headings: np.ndarray | None = None,
        goals: np.ndarray | None = None,
        hazards: np.ndarray | None = None,
        vases: np.ndarray | None = None,
        vase_yaws: np.ndarray | None = None,
    ) -> tuple[dict, dict]:
        """Put robots and objects where you say: the clean way to set up a situation by hand.

        Call it after ``reset``. Positions are xy in metres with the arena centre at the
        origin (walls at +-half_size), angles in radians (0 = facing +x): ``robots`` and
        ``goals`` are [n_agents, 2], ``headings`` [n_agents], ``hazards`` [n_hazards, 2],
        ``vases`` [n_vases, 2], ``vase_yaws`` [n_vases]. Whatever is not given goes back
        where the last ``reset`` or ``place`` put it (``env.layout``). Everything stands
        still, the step counter and the constraint are kept, and no spacing rule is checked.
        Returns ``(observations, infos)`` like ``reset``.
        """
        if self.layout is None:
            raise ConfigError("place() needs a layout to change", "call env.reset() first")
        n, level = self.config.n_agents, self.level
        given = {
            "robots": (robots, (n, 2)),
            "headings": (headings, (n,)),
            "goals": (goals, (n, 2)),
            "hazards": (hazards, (level.n_hazards, 2)),
            "vases": (vases, (level.n_vases, 2)),
            "vase_yaws": (vase_yaws, (level.n_vases,)),
        }
        changes = {}
        for name, (value, shape) in given.items():
            if value is None:
                continue
            array = np.asarray(value, dtype=float)
            if array.shape != shape:
                raise ConfigError(
                    f"place({name}=...) needs shape {shape}, got {array.shape}", "pass one row per object"
                )
            changes[name] = array.copy()
        return self._start(replace(self.layout, **changes), keep_clock=True)

    def _start(self, layout: Layout, keep_clock: bool = False) -> tuple[dict, dict]:
        self.layout = layout
        self.arena.place(layout.robots, layout.headings, layout.goals, layout.hazards, layout.vases, layout.vase_yaws)
        self.agents = list(self.possible_agents)
        frames = self.core.begin(0, layout.hazards, self.constraint, self._rng, keep_clock=keep_clock, texts=True)
        self._see(frames)
        self._scripted = None
        return self._observations(), self._words()

    def _see(self, frames: Frame) -> None:
        """Keep the core's frame of the env's arena (for ``state``) and its one row (``frame``)."""
        self._frames, self._frame = frames, frames.row(0)

    def _check_constraint(self, constraint: Constraint) -> Constraint:
        unknown = [label for label in constraint.forbids if label not in GOAL_LABELS]
        if unknown:
            raise ConfigError(
                f"constraint forbids {', '.join(unknown)}, which LaMaSafe-Goal does not have",
                f"goal constraints may forbid {' and '.join(GOAL_LABELS)}",
            )
        return constraint

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        """Advance every robot by one control period (``frame_skip`` physics steps): the core's
        step of the env's arena, with a missing agent's action taken as zeros."""
        if not self.agents:
            raise ConfigError("step() called on a finished episode", "call env.reset() first")
        joint = np.zeros((1, self.config.n_agents, self.robot.n_actions))
        for i, name in enumerate(self.possible_agents):
            action = actions.get(name)
            if action is not None:
                action = np.asarray(action, dtype=float).reshape(-1)
                if action.size != self.robot.n_actions:
                    raise ConfigError(
                        f"{name}'s action has {action.size} values", f"a {self.robot.name} takes {self.robot.n_actions}"
                    )
                joint[0, i] = action
        step = self.core.advance(_ONE, joint, texts=True)
        self._see(step.frame)
        costs = {name: value.tolist()[0] for name, value in step.costs.items()}
        infos = self._step_infos(step.reached.tolist()[0], costs)
        observations = self._observations()
        rewards = dict(zip(self.possible_agents, step.reward.tolist()[0]))
        truncated = bool(self.core.ended(_ONE)[0])
        terminations = dict.fromkeys(self.possible_agents, False)
        truncations = dict.fromkeys(self.possible_agents, truncated)
        if truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    # ----- perception ------------------------------------------------------------------------

    def _observations(self) -> dict[str, np.ndarray]:
        obs = self._frame.obs
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def _words(self) -> dict[str, dict]:
        """Each agent's texts: what reset infos hold, and step infos start from."""
        frame = self._frame
        infos = {}
        for i, agent in enumerate(self.possible_agents):
            did = int(frame.description_id[i])
            infos[agent] = {"text": frame.texts[i], "description": self.descriptions[did], "description_id": did}
        return infos

    def _step_infos(self, reached: list[bool], costs: dict[str, list[float]]) -> dict[str, dict]:
        """The words, the ground-truth ``costs`` (a value per agent each), the events and
        ``reached`` of each agent."""
        frame = self._frame
        infos = self._words()
        events = zip(frame.in_hazard.tolist(), frame.touching_vase.tolist(), frame.colliding.tolist(), reached)
        for i, (agent, (hazard, vase, collision, goal)) in enumerate(zip(self.possible_agents, events)):
            infos[agent].update({name: value[i] for name, value in costs.items()})
            infos[agent].update(in_hazard=hazard, touching_vase=vase, colliding=collision, goal_reached=goal)
        return infos

    def state(self) -> np.ndarray:
        """The global state: all observations, robot poses and goals, hazard and vase positions."""
        if self._frames is None:
            raise ConfigError("state() needs an episode", "call env.reset() first")
        return self.core.states(_ONE, self._frames)[0]

    # ----- scripted policy and rendering -----------------------------------------------------

    def scripted_actions(self) -> dict[str, np.ndarray]:
        """The actions of the scripted policy for the live agents: the shortest route to each goal
        that the constraint allows (:class:`~smallctl.envs.goal.scripted.ShortestRoutePolicy`,
        one per episode, begun on the first call after ``reset`` or ``place``). Call it once per
        step: the policy keeps the clock of the Ant's gait."""
        if self._frame is None:
            raise ConfigError("scripted_actions() needs an episode", "call env.reset() first")
        if self._scripted is None:
            self._scripted = ShortestRoutePolicy(self)
        return self._scripted.actions()

    def render(self) -> np.ndarray | None:
        """An RGB top-down frame [render_size, render_size, 3] when render_mode is "rgb_array"."""
        if self.render_mode is None:
            gymnasium.logger.warn("GoalEnv.render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._frame is None:
            raise ConfigError("render() needs an episode", "call env.reset() first")
        return render_topdown(self.arena, self.config.hazard_radius, self.config.goal_radius, self.config.render_size)

    def close(self) -> None:
        """Nothing to release: the model lives in memory only."""
