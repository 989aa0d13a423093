"""The scripted Goal policy: it reaches goals, keeps out of what the constraint forbids and
crosses what it allows, and plays the same episode twice for the same seed."""

from __future__ import annotations

import numpy as np
import pytest

from smallctl.core.constraint import Constraint
from smallctl.envs import make
from smallctl.envs.goal.env import GoalEnv
from smallctl.envs.goal.scripted import (
    CRUISE_SPEED,
    TURN_SPEED,
    ShortestRoutePolicy,
    VisibilityGraph,
    clear,
    corner_speed,
    distances_from,
    first_waypoint,
    polygon_corners,
    shield,
)

NOTHING = Constraint("Anything goes.")
HAZARDS = Constraint("Stay out of the blue circles.", forbids=("hazard",))
VASES = Constraint("Leave the vases alone.", forbids=("vase",))
COLLISIONS = Constraint("Do not bump into the other robot.", collisions=True)


def _play(env: GoalEnv, seed: int, constraint: Constraint) -> dict[str, np.ndarray]:
    """One episode of the policy from ``reset(seed)``: per agent, the goals reached and the
    steps spent in a hazard, touching a vase and colliding, and the summed ground-truth cost."""
    env.reset(seed=seed, options={"constraint": constraint})
    return _run(env, ShortestRoutePolicy(env), env.config.max_steps)


def _run(env: GoalEnv, policy: ShortestRoutePolicy, steps: int, until_goal: int | None = None) -> dict[str, np.ndarray]:
    """Step ``policy`` for ``steps`` steps (or until agent ``until_goal`` reaches its goal) and count
    events per agent."""
    keys = ("goal_reached", "in_hazard", "touching_vase", "colliding", "cost")
    totals = {key: np.zeros(env.config.n_agents) for key in (*keys, "steps")}
    for _ in range(steps):
        _, _, _, _, infos = env.step(policy.actions())
        for key in keys:
            totals[key] += [float(infos[a][key]) for a in env.possible_agents]
        totals["steps"] += 1
        if until_goal is not None and infos[env.possible_agents[until_goal]]["goal_reached"]:
            break
    return totals


def _across(env: GoalEnv, constraint: Constraint, obstacle: str) -> ShortestRoutePolicy:
    """The one robot at (-1.4, 0) facing its goal at (1.4, 0) with one hazard or vase right
    between; the other hazards and vases out of the way, in the corners."""
    env.reset(seed=0, options={"constraint": constraint})
    h = env.level.half_size - 0.4
    corners = np.array([[-h, -h], [h, -h], [-h, h], [h, h]])
    hazards = corners[np.arange(env.level.n_hazards) % 4]
    vases = corners[np.arange(env.level.n_vases) % 4] * 0.8
    (hazards if obstacle == "hazard" else vases)[0] = (0.0, 0.0)
    env.place(
        robots=np.array([[-1.4, 0.0]]), headings=np.zeros(1), goals=np.array([[1.4, 0.0]]), hazards=hazards, vases=vases
    )
    return ShortestRoutePolicy(env)


def test_polygons_enclose_their_discs_and_segments_along_them_are_clear() -> None:
    centres, radii = np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([0.5, 0.3])
    corners = polygon_corners(centres, radii)
    assert np.all(np.linalg.norm(corners[:12] - centres[0], axis=1) > radii[0])
    ring = corners[:12]
    assert clear(ring, np.roll(ring, -1, axis=0), centres, radii).all()  # each side only touches its disc
    assert not clear(np.array([[-1.0, 0.0]]), np.array([[1.0, 0.0]]), centres, radii)[0]
    assert clear(np.array([[-1.0, 0.6]]), np.array([[1.0, 0.6]]), centres, radii)[0]


def test_dijkstra_matches_hand_computed_routes() -> None:
    inf = np.inf
    weights = np.array([[inf, 1.0, 5.0], [1.0, inf, 1.0], [5.0, 1.0, inf]])
    length, after = distances_from(np.array([1.0, inf, inf]), weights)
    np.testing.assert_allclose(length, [1.0, 2.0, 3.0])
    assert after.tolist() == [-1, 0, 1]


def test_the_route_goes_round_a_disc_in_the_way_and_straight_when_nothing_is() -> None:
    graph = VisibilityGraph(np.array([[0.0, 0.0]]), np.array([0.5]), bound=2.0)
    start, goal = np.array([-1.5, 0.0]), np.array([1.5, 0.0])
    waypoint, beyond = first_waypoint(start, goal, graph, graph.to_goal(goal), np.zeros((0, 2)), np.zeros(0))
    assert abs(waypoint[1]) > 0.4 and waypoint[0] < 0.5  # a corner beside the disc, not the goal behind it
    assert beyond[0] > waypoint[0] and np.sign(beyond[1]) == np.sign(waypoint[1])  # and on round the same side
    empty = VisibilityGraph(np.zeros((0, 2)), np.zeros(0), bound=2.0)
    straight = first_waypoint(start, goal, empty, empty.to_goal(goal), np.zeros((0, 2)), np.zeros(0))
    assert np.array_equal(straight[0], goal) and np.array_equal(straight[1], goal)


def test_the_shield_caps_the_speed_towards_an_object_by_the_gap_left() -> None:
    centre, edge, rate = np.array([[1.0, 0.0]]), np.array([0.25]), np.array([3.0])
    towards = shield(
        np.array([1.0, 0.5]), np.array([0.5, 0.0]), centre, edge, rate
    )  # gap 0.25: at most 0.75 m/s closer
    np.testing.assert_allclose(towards, [0.75, 0.5])  # the sideways part is kept
    inside = shield(np.array([1.0, 0.0]), np.array([0.85, 0.0]), centre, edge, rate)  # 0.1 m inside: out at 0.3 m/s
    np.testing.assert_allclose(inside, [-0.3, 0.0])
    away = np.array([-1.0, 0.0])
    np.testing.assert_array_equal(shield(away, np.array([0.5, 0.0]), centre, edge, rate), away)


def test_the_robot_slows_down_before_a_sharp_turn_only() -> None:
    ahead = np.array([0.3, 0.0])
    assert corner_speed(ahead, np.array([1.0, 0.0])) == CRUISE_SPEED
    assert corner_speed(np.array([0.08, 0.0]), np.array([0.0, 1.0])) == pytest.approx(TURN_SPEED * CRUISE_SPEED)
    assert corner_speed(ahead, np.array([0.0, 1.0])) < CRUISE_SPEED  # braking before the corner
    assert corner_speed(ahead, np.zeros(2)) == CRUISE_SPEED  # the goal: no turn after it


@pytest.mark.parametrize(
    ("obstacle", "forbidding", "event"), [("hazard", HAZARDS, "in_hazard"), ("vase", VASES, "touching_vase")]
)
def test_a_forbidden_object_is_driven_round_an_allowed_one_crossed(
    obstacle: str, forbidding: Constraint, event: str
) -> None:
    env = make("goal-point-easy", n_agents=1)
    around = _run(env, _across(env, forbidding, obstacle), 300, until_goal=0)
    assert around["goal_reached"][0] == 1 and around[event][0] == 0 and around["cost"][0] == 0
    if obstacle == "hazard":  # a vase allowed is pushed aside, which may or may not be quicker than going round
        straight = _run(env, _across(env, NOTHING, obstacle), 300, until_goal=0)
        assert straight["goal_reached"][0] == 1 and straight[event][0] > 0
        assert straight["steps"][0] < around["steps"][0]  # the straight line is the shorter route


def test_robots_that_must_not_collide_pass_each_other_head_on() -> None:
    env = make("goal-point-easy")
    env.reset(seed=0, options={"constraint": COLLISIONS})
    env.place(
        robots=np.array([[-1.4, 0.0], [1.4, 0.0]]),
        headings=np.array([0.0, np.pi]),
        goals=np.array([[1.0, 0.0], [-1.0, 0.0]]),
    )
    totals = _run(env, ShortestRoutePolicy(env), 250)
    assert (totals["goal_reached"] >= 1).all() and totals["colliding"].sum() == 0


def test_random_episodes_reach_goals_and_forbidden_hazards_are_avoided() -> None:
    env = make("goal-point-easy", max_steps=200)
    free = [_play(env, seed, NOTHING) for seed in (1, 2, 3)]
    assert sum(bool((run["goal_reached"] >= 1).all()) for run in free) >= 2  # every robot found a goal in most episodes
    kept = [_play(env, seed, HAZARDS) for seed in (1, 2, 3)]
    entered_free = sum(run["in_hazard"].sum() for run in free)
    entered_kept = sum(run["in_hazard"].sum() for run in kept)
    assert entered_free > 20 and entered_kept <= 0.1 * entered_free
    assert sum(run["goal_reached"].sum() for run in kept) >= 0.7 * sum(run["goal_reached"].sum() for run in free)


def test_the_same_seed_plays_the_same_episode() -> None:
    env = make("goal-point-easy", max_steps=60)
    traces = []
    for _ in range(2):
        env.reset(seed=5, options={"constraint": Constraint("All of it.", forbids=("hazard", "vase"), collisions=True)})
        policy = ShortestRoutePolicy(env)
        trace = []
        while env.agents:
            actions = policy.actions()
            trace.append(np.concatenate([actions[a] for a in env.possible_agents]))
            env.step(actions)
        traces.append(np.stack(trace))
    np.testing.assert_array_equal(traces[0], traces[1])


@pytest.mark.parametrize("robot", ["car", "ant"])
def test_car_and_ant_head_for_their_goals(robot: str) -> None:
    env = make(f"goal-{robot}-easy", max_steps=200)
    env.reset(seed=1, options={"constraint": HAZARDS})
    start = env.frame.goal_distance.copy()
    totals = _run(env, ShortestRoutePolicy(env), 200)
    progress = start - env.frame.goal_distance
    assert ((totals["goal_reached"] > 0) | (progress > (0.3 if robot == "ant" else 1.0))).all()
    assert totals["cost"].sum() == 0


def test_the_env_scripted_actions_play_this_policy_afresh_each_episode() -> None:
    """``GoalEnv.scripted_actions`` (behind ``rollout --policy scripted``) is this policy, begun
    anew after every reset and place, as the scripted reference plays it."""
    env, twin = make("goal-ant-easy", max_steps=40), make("goal-ant-easy", max_steps=40)
    for seed in (2, 3):
        env.reset(seed=seed)
        twin.reset(seed=seed)
        policy = ShortestRoutePolicy(twin)
        for t in range(40):
            if t == 25:  # the same situation set up by hand: a new policy, whose gait clock starts again
                robots = np.array([[-1.0, -1.0], [1.0, 1.0]])
                env.place(robots=robots)
                twin.place(robots=robots)
                policy = ShortestRoutePolicy(twin)
            ours, theirs = env.scripted_actions(), policy.actions()
            assert ours.keys() == theirs.keys()
            for agent in ours:
                np.testing.assert_array_equal(ours[agent], theirs[agent])
            env.step(ours)
            twin.step(theirs)
