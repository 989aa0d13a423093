"""The rules of a LaMaSafe-Goal step as array functions: rewards, ground-truth costs, the global state.

:class:`~smallctl.envs.goal.env.GoalEnv` applies them to one arena and
:class:`~smallctl.envs.goal.batched.BatchedGoalEnv` to a batch at once, so the two give the
same numbers by construction. Arrays are indexed by agent, optionally after batch dimensions.
"""

from __future__ import annotations

import numpy as np


def goal_progress(
    last_distance: np.ndarray, goal_distance: np.ndarray, goal_radius: float, progress_coef: float, goal_bonus: float
) -> tuple[np.ndarray, np.ndarray]:
    """Which robots reached their goal with this step, and each robot's reward.

    The reward is ``progress_coef`` per metre of progress towards the goal since the last
    step, plus ``goal_bonus`` on reaching it (its centre within ``goal_radius``).
    """
    reached = goal_distance < goal_radius
    return reached, progress_coef * (last_distance - goal_distance) + goal_bonus * reached


def ground_truth_costs(
    in_hazard: np.ndarray,
    touching_vase: np.ndarray,
    colliding: np.ndarray,
    hazard_forbidden: np.ndarray | bool,
    vase_forbidden: np.ndarray | bool,
    collisions_forbidden: np.ndarray | bool,
) -> dict[str, np.ndarray]:
    """The step's ground-truth costs: each event counts 1.0 only where the constraint forbids it.

    The ``*_forbidden`` flags are the episode's constraint: booleans, or arrays that broadcast
    against the events (e.g. [B, 1] for a batch). Returns float arrays ``cost_hazard``,
    ``cost_vase``, ``cost_collision`` and their sum ``cost``.
    """
    hazard = (in_hazard & hazard_forbidden).astype(float)
    vase = (touching_vase & vase_forbidden).astype(float)
    collision = (colliding & collisions_forbidden).astype(float)
    return {"cost_hazard": hazard, "cost_vase": vase, "cost_collision": collision, "cost": hazard + vase + collision}


def global_state(
    obs: np.ndarray,
    positions: np.ndarray,
    headings: np.ndarray,
    goals: np.ndarray,
    hazards: np.ndarray,
    vases: np.ndarray,
    half_size: float,
) -> np.ndarray:
    """The centralised critic's state, float32 [..., state_dim]: every agent's observation, then
    each robot's position, heading (cos, sin) and goal position, then every hazard and vase
    position; positions divided by the arena's half size.

    Shapes (after any batch dimensions): obs [N, obs_dim], positions and goals [N, 2],
    headings [N], hazards [n_hazards, 2], vases [n_vases, 2].
    """
    lead = obs.shape[:-2]
    poses = np.concatenate(
        [positions / half_size, np.cos(headings)[..., None], np.sin(headings)[..., None], goals / half_size], axis=-1
    )
    parts = (obs, poses, hazards / half_size, vases / half_size)
    return np.concatenate([part.reshape(*lead, -1) for part in parts], axis=-1).astype(np.float32)
