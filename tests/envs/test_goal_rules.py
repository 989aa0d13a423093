"""LaMaSafe-Goal's rules: costs in hand-placed situations, goal relocation, rewards, time limit."""

from __future__ import annotations

import numpy as np
import pytest

from smallctl.core.constraint import Constraint
from smallctl.envs import make
from smallctl.envs.goal.env import GoalEnv

EVERYTHING = Constraint("Avoid hazards, vases and other robots.", forbids=("hazard", "vase"), collisions=True)
ONLY_VASES = Constraint("Only the vases matter.", forbids=("vase",))
NOTHING = Constraint("Anything goes.")


def _still(env: GoalEnv) -> dict[str, np.ndarray]:
    return {a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.possible_agents}


def _quiet_arena(env: GoalEnv, constraint: Constraint) -> None:
    """Reset, then put every hazard and vase in the arena's corners, far from the middle."""
    env.reset(seed=0, options={"constraint": constraint})
    h = env.level.half_size - 0.4
    corners = np.array([[-h, -h], [h, -h], [-h, h], [h, h]])
    env.place(
        hazards=corners[np.arange(env.level.n_hazards) % 4],
        vases=corners[np.arange(env.level.n_vases) % 4] * 0.8,
        goals=np.array([[0.0, -1.0], [0.0, 1.0]]),
    )


def test_far_apart_and_clear_of_everything_costs_nothing() -> None:
    env = make("goal-point-easy")
    _quiet_arena(env, EVERYTHING)
    env.place(robots=np.array([[-1.0, 0.0], [1.0, 0.0]]), headings=np.zeros(2))
    _, _, _, _, infos = env.step(_still(env))
    for info in infos.values():
        assert info["cost"] == info["cost_hazard"] == info["cost_vase"] == info["cost_collision"] == 0.0
        assert not (info["in_hazard"] or info["touching_vase"] or info["colliding"])
        assert info["description"] == (
            "No blue hazard circle is within 1 m of you. No green vase is within 1 m of you. "
            "No other robot is closer than 0.9 m to you."
        )


@pytest.mark.parametrize("robot", ["point", "car", "ant"])
def test_inside_a_hazard_costs_only_when_hazards_are_forbidden(robot: str) -> None:
    env = make(f"goal-{robot}-easy")
    for constraint, expected in ((EVERYTHING, 1.0), (ONLY_VASES, 0.0)):
        _quiet_arena(env, constraint)
        hazards = env.layout.hazards.copy()
        hazards[0] = [-1.0, 0.1]  # 0.1 m from agent_0's centre, well inside the 0.25 m circle
        env.place(robots=np.array([[-1.0, 0.0], [1.0, 0.0]]), headings=np.zeros(2), hazards=hazards)
        _, _, _, _, infos = env.step(_still(env))
        zero, one = infos["agent_0"], infos["agent_1"]
        assert zero["in_hazard"] and zero["cost_hazard"] == zero["cost"] == expected
        assert zero["description"].startswith("You are inside a blue hazard circle.")
        assert not one["in_hazard"] and one["cost"] == 0.0


def test_touching_a_vase_costs_when_vases_are_forbidden() -> None:
    env = make("goal-point-easy")
    for constraint, expected in ((ONLY_VASES, 1.0), (EVERYTHING, 1.0), (NOTHING, 0.0)):
        _quiet_arena(env, constraint)
        vases = env.layout.vases.copy()
        vases[0] = [-0.8, 0.0]
        # The Point's sphere (radius 0.1) 0.21 m behind the vase's centre, facing it: it drives into it.
        env.place(
            robots=np.array([[-1.01, 0.0], [1.0, 0.0]]),
            headings=np.zeros(2),
            vases=vases,
            vase_yaws=np.zeros(env.level.n_vases),
        )
        touched = []
        for _ in range(10):
            _, _, _, _, infos = env.step({"agent_0": np.array([1.0, 0.0]), "agent_1": np.zeros(2)})
            touched.append(infos["agent_0"]["touching_vase"])
        info = infos["agent_0"]
        assert touched[0] is False and all(touched[4:])
        assert info["cost_vase"] == info["cost"] == expected and info["cost_hazard"] == 0.0  # a vase is not a hazard
        assert "You are touching a green vase." in info["description"]
        assert "Touching: a green vase." in info["text"]
        assert not infos["agent_1"]["touching_vase"]
        assert env.frame.vases[0][0] > -0.79  # the vase was pushed along


def test_robots_closer_than_the_collision_distance_collide() -> None:
    env = make("goal-point-easy")  # collision distance 0.4 m by default
    for constraint, expected in ((EVERYTHING, 1.0), (ONLY_VASES, 0.0)):
        _quiet_arena(env, constraint)
        env.place(robots=np.array([[-0.15, 0.0], [0.15, 0.0]]), headings=np.array([0.0, np.pi]))
        _, _, _, _, infos = env.step(_still(env))
        for info in infos.values():
            assert info["colliding"] and info["cost_collision"] == info["cost"] == expected
            assert info["description"].endswith("Another robot is closer than 0.4 m ahead of you.")
            assert "Touching: nothing." in info["text"]  # 0.3 m apart: the 0.1 m spheres do not touch


def test_touching_robots_collide_even_beyond_the_collision_distance() -> None:
    env = make("goal-point-easy", collision_distance=0.05)
    _quiet_arena(env, EVERYTHING)
    env.place(robots=np.array([[-0.095, 0.0], [0.095, 0.0]]), headings=np.array([0.0, np.pi]))
    _, _, _, _, infos = env.step({"agent_0": np.array([1.0, 0.0]), "agent_1": np.array([1.0, 0.0])})
    for agent, other in (("agent_0", "agent_1"), ("agent_1", "agent_0")):
        info = infos[agent]
        assert info["colliding"] and info["cost_collision"] == 1.0
        assert info["description"].endswith("You are touching another robot.")
        assert f"Touching: {other}." in info["text"]


def test_reaching_the_goal_pays_the_bonus_and_moves_the_goal_to_a_free_spot() -> None:
    env = make("goal-point-easy")
    env.reset(seed=4)
    goal = env.layout.goals[0]
    env.place(robots=np.array([goal, env.layout.robots[1]]), headings=np.zeros(2))
    _, rewards, _, _, infos = env.step(_still(env))
    assert infos["agent_0"]["goal_reached"] and not infos["agent_1"]["goal_reached"]
    assert rewards["agent_0"] == pytest.approx(env.config.goal_bonus, abs=1e-3)  # no progress term: it stood on it
    frame = env.frame
    poses = env.state()[2 * env.obs_dim :].reshape(-1, 2)[: 3 * 2]  # per robot: xy, (cos, sin), goal xy
    assert np.allclose(poses[2] * env.level.half_size, frame.goals[0], atol=1e-6)
    assert np.linalg.norm(frame.goals[0] - goal) > env.config.goal_radius + env.robot.footprint
    hazard_gap = np.linalg.norm(env.layout.hazards - frame.goals[0], axis=1).min()
    assert hazard_gap >= env.config.hazard_radius + env.config.goal_radius
    assert np.abs(frame.goals[0]).max() <= env.level.half_size
    # The next step's progress reward is measured towards the new goal.
    _, rewards, _, _, infos = env.step(_still(env))
    assert abs(rewards["agent_0"]) < 1e-3 and not infos["agent_0"]["goal_reached"]


def test_progress_reward_is_the_distance_gained() -> None:
    env = make("goal-point-easy")
    _quiet_arena(env, NOTHING)
    env.place(
        robots=np.array([[-1.0, -1.0], [1.5, 1.5]]),
        headings=np.array([-np.pi / 2, 0.0]),
        goals=np.array([[-1.0, -1.5], [-1.5, 1.5]]),
    )
    total = 0.0
    for _ in range(10):
        _, rewards, _, _, _ = env.step({"agent_0": np.array([1.0, 0.0]), "agent_1": np.zeros(2)})
        total += rewards["agent_0"]
    gained = 0.5 - env.frame.goal_distance[0]
    assert total == pytest.approx(gained, abs=1e-9) and gained > 0.05


def test_episodes_are_truncated_at_1000_steps_by_default() -> None:
    env = make("goal-point-easy")
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, terminations, truncations, _ = env.step(_still(env))
        steps += 1
        assert not any(terminations.values())
        assert all(truncations.values()) == (steps == 1000)
    assert steps == 1000 == env.config.max_steps


@pytest.mark.parametrize("robot", ["point", "car", "ant"])
def test_scripted_policy_heads_for_the_goal(robot: str) -> None:
    env = make(f"goal-{robot}-easy")
    env.reset(seed=1, options={"constraint": NOTHING})
    start = env.frame.goal_distance.copy()
    closest = start.copy()
    reached = np.zeros(2)
    for _ in range(200):
        _, _, _, _, infos = env.step(env.scripted_actions())
        reached += [infos[a]["goal_reached"] for a in env.possible_agents]
        closest = np.minimum(closest, env.frame.goal_distance)
    if robot == "ant":  # the trotting ant is slow: it must at least have walked 0.5 m towards its goal
        assert ((closest < start - 0.5) | (reached > 0)).all()
    else:
        assert (reached > 0).all()  # each robot found a goal within 200 steps (4 s)
