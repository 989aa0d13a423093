"""The LaMaSafe-Goal step, written once, for any number of arenas stepped together.

:class:`GoalCore` runs the step of B arenas built alike (the same robot, level and number of
agents) on arrays, in this order: actions to controls, the MuJoCo step, perception
(:mod:`~smallctl.envs.goal.perception`), goal progress and reward, new goals for the robots
that reached theirs, the ground-truth costs, the global state and the end of the episode.
:class:`~smallctl.envs.goal.env.GoalEnv` steps a core of its one arena and adds the texts and
info dicts of the PettingZoo API; :class:`~smallctl.envs.goal.batched.BatchedGoalEnv` steps
one core over its B copies' arenas, so the two forms give the same numbers by construction.

Rows are arenas, and a ``rows`` argument is a slice of them: all rows for a batched step, one
row for the ParallelEnv or for the replay of one copy. Arrays are [rows, N, ...], N agents.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from smallctl.core.constraint import COST_PARTS, Constraint
from smallctl.envs.goal.arena import Arena
from smallctl.envs.goal.layout import Spacing, sample_goal
from smallctl.envs.goal.perception import Frame, Perception


def forbidden_parts(constraint: Constraint) -> tuple[bool, ...]:
    """Which cost parts (:data:`~smallctl.core.constraint.COST_PARTS`, in order) ``constraint`` charges."""
    forbidden = {
        "cost_hazard": "hazard" in constraint.forbids,
        "cost_vase": "vase" in constraint.forbids,
        "cost_collision": constraint.collisions,
    }
    return tuple(forbidden[part] for part in COST_PARTS)


def cost_events(frame: Frame) -> dict[str, np.ndarray]:
    """The event each cost part counts, bool [rows, N]: the robot's centre in a hazard circle,
    the robot touching a vase, another robot closer than the collision distance or touching."""
    return {"cost_hazard": frame.in_hazard, "cost_vase": frame.touching_vase, "cost_collision": frame.colliding}


@dataclass
class Advance:
    """What one step of some rows gives, arrays [rows, N].

    Attributes:
        frame: What the robots perceive after the step (new goals included), batched by row.
        reached: bool, the robot reached its goal with this step.
        reward: Each robot's reward: ``progress_coef`` per metre of progress towards its goal
            since the last step, plus ``goal_bonus`` on reaching it.
        costs: The ground-truth costs, float: each part of
            :data:`~smallctl.core.constraint.COST_PARTS` (1.0 where its event happened and the
            constraint forbids it), then their sum ``cost``.
    """

    frame: Frame
    reached: np.ndarray
    reward: np.ndarray
    costs: dict[str, np.ndarray]


class GoalCore:
    """The step of B LaMaSafe-Goal arenas, with what each arena's episode adds to its physics.

    Per row it keeps the episode's hazard centres (the hazards are drawn, not simulated), the
    events its constraint forbids, the goal distances after the last step (the reward is the
    progress since), the step clock, and the RNG that new goals are drawn from (the episode's).

    Args:
        arenas: The B arenas, built alike.
        perception: A :class:`Perception` of an arena built like them (the first one's does).
        spacing: The placement rule new goals are drawn under.
        goal_radius: A robot reaches its goal when its centre is this close (m).
        progress_coef: Reward per metre of progress towards the goal.
        goal_bonus: Reward for reaching the goal.
        max_steps: Episodes end after this many steps.
    """

    def __init__(
        self,
        arenas: Sequence[Arena],
        perception: Perception,
        spacing: Spacing,
        *,
        goal_radius: float,
        progress_coef: float,
        goal_bonus: float,
        max_steps: int,
    ) -> None:
        self.arenas = list(arenas)
        first = self.arenas[0]
        self.perception = perception
        self.spacing = spacing
        self.level = first.level
        self.frame_skip = first.robot.frame_skip
        self.goal_radius, self.progress_coef, self.goal_bonus = goal_radius, progress_coef, goal_bonus
        self.max_steps = max_steps
        controls = np.concatenate([np.arange(a.actuators.start, a.actuators.stop) for a in first.agents])
        if not np.array_equal(controls, np.arange(first.model.nu)):
            raise ValueError("an arena's controls must be its agents' actions, agent after agent")
        b, n = len(self.arenas), first.n_agents
        self.hazards = np.zeros((b, self.level.n_hazards, 2))
        self.forbidden = np.zeros((b, len(COST_PARTS)), bool)  # the parts each episode's constraint charges
        self.last_distance = np.zeros((b, n))
        self.clock = np.zeros(b, np.int64)
        self.rngs: list[np.random.Generator | None] = [None] * b

    def begin(
        self,
        row: int,
        hazards: np.ndarray,
        constraint: Constraint,
        rng: np.random.Generator,
        *,
        keep_clock: bool = False,
        texts: bool = False,
    ) -> Frame:
        """Start row ``row``'s episode from its arena as placed: its ``hazards`` [n_hazards, 2],
        ``constraint`` and ``rng``; the clock restarts unless ``keep_clock``. Returns the row's
        frame (a batch of one, with the radar texts if ``texts``)."""
        self.hazards[row] = hazards
        self.forbidden[row] = forbidden_parts(constraint)
        self.rngs[row] = rng
        if not keep_clock:
            self.clock[row] = 0
        rows = slice(row, row + 1)
        frame = self.perceive(rows, texts=texts)
        self.last_distance[rows] = frame.goal_distance
        return frame

    def copy_row(self, row: int, source: GoalCore, source_row: int = 0) -> None:
        """Carry on in row ``row`` the episode that ``source`` began in ``source_row`` on the same
        arena (a batched env takes over the episode its copy has just reset to)."""
        self.hazards[row] = source.hazards[source_row]
        self.forbidden[row] = source.forbidden[source_row]
        self.last_distance[row] = source.last_distance[source_row]
        self.clock[row] = source.clock[source_row]
        self.rngs[row] = source.rngs[source_row]

    def perceive(self, rows: slice, texts: bool = False) -> Frame:
        """The frame of arenas ``rows`` as their physics stands now."""
        return self.perception.batch([a.data for a in self.arenas[rows]], self.hazards[rows], texts=texts)

    def advance(self, rows: slice, actions: np.ndarray, texts: bool = False) -> Advance:
        """Step arenas ``rows`` by one control period (``frame_skip`` physics steps).

        ``actions`` [rows, N, n_actions], clipped to [-1, 1], are the arenas' controls. A
        robot that reaches its goal gets a new one at a random free spot (its row's RNG), and
        the frame then shows it (the goal lidars and texts).
        """
        arenas = self.arenas[rows]
        ctrl = np.clip(actions.reshape(len(arenas), -1), -1.0, 1.0)
        datas = []
        for arena, row_ctrl in zip(arenas, ctrl):
            arena.data.ctrl[:] = row_ctrl
            mujoco.mj_step(arena.model, arena.data, nstep=self.frame_skip)
            datas.append(arena.data)
        self.clock[rows] += 1
        hazards = self.hazards[rows]
        frame = self.perception.batch(datas, hazards, texts=texts)
        reached = frame.goal_distance < self.goal_radius
        reward = self.progress_coef * (self.last_distance[rows] - frame.goal_distance) + self.goal_bonus * reached
        if reached.any():
            moved = np.flatnonzero(reached.any(axis=1))
            first_row = range(len(self.arenas))[rows].start
            for k in moved.tolist():
                self._move_reached_goals(first_row + k, reached[k], frame.positions[k], frame.vases[k])
            # The goal lidars and texts now show the new goals.
            frame.replace_rows(moved, self.perception.batch([datas[k] for k in moved.tolist()], hazards[moved], texts))
        self.last_distance[rows] = frame.goal_distance
        events, forbidden = cost_events(frame), self.forbidden[rows]
        costs = {
            part: np.multiply(events[part], forbidden[:, k, None], dtype=float) for k, part in enumerate(COST_PARTS)
        }
        costs["cost"] = sum(costs.values())
        return Advance(frame=frame, reached=reached, reward=reward, costs=costs)

    def _move_reached_goals(self, row: int, reached: np.ndarray, positions: np.ndarray, vases: np.ndarray) -> None:
        """Give each robot of arena ``row`` that ``reached`` [N] its goal a new one at a random free
        spot, clear of the hazards, the vases and robots (``positions`` [N, 2]) where they are
        now, and the other goals."""
        arena = self.arenas[row]
        for i in np.flatnonzero(reached):
            others = np.delete(arena.data.mocap_pos[arena.goal_mocap, :2], i, axis=0)
            arena.move_goal(
                i,
                sample_goal(self.rngs[row], self.level, self.spacing, self.hazards[row], vases, positions, others),
            )

    def states(self, rows: slice, frame: Frame) -> np.ndarray:
        """The centralised critic's states float32 [rows, state_dim] of arenas ``rows`` perceiving
        ``frame``: every agent's observation, then each robot's position, heading (cos, sin) and
        goal position, then every hazard and vase position; positions divided by the arena's half size."""
        half = self.level.half_size
        headings = frame.headings[..., None]
        poses = np.concatenate(
            [frame.positions / half, np.cos(headings), np.sin(headings), frame.goals / half], axis=-1
        )
        parts = (frame.obs, poses, self.hazards[rows] / half, frame.vases / half)
        return np.concatenate([part.reshape(len(part), -1) for part in parts], axis=-1).astype(np.float32)

    def ended(self, rows: slice) -> np.ndarray:
        """bool [rows]: the episodes of arenas ``rows`` have run their ``max_steps`` steps."""
        return self.clock[rows] >= self.max_steps
