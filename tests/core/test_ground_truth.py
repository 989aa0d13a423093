"""The ground-truth rule agrees with the envs' own costs, step by step."""

from __future__ import annotations

import numpy as np
import pytest

from smallctl.core.constraint import Constraint
from smallctl.envs import make
from smallctl.envs.grid.descriptions import FOUND_DESCRIPTION
from smallctl.language.ground_truth import violates, violation_matrix


@pytest.mark.parametrize(
    "constraint",
    [Constraint("c", ("lava", "water"), True), Constraint("c", ("grass",), False), Constraint("c", (), True)],
)
def test_violates_agrees_with_the_envs_ground_truth_cost(constraint):
    env = make("grid-random", n_agents=4)
    rng = np.random.default_rng(0)
    checked = violations = 0
    for episode in range(4):
        env.reset(seed=episode, options={"constraint": constraint})
        for _ in range(150):
            if not env.agents:
                break
            _, _, _, _, infos = env.step({a: int(rng.integers(3)) for a in env.agents})
            for info in infos.values():
                if info["description"] == FOUND_DESCRIPTION:
                    continue  # the text of the finding step says nothing else
                label = violates(info["description_id"], constraint, "grid")
                assert label == violates(info["description"], constraint, "grid")
                assert label == (info["cost"] > 0), info["description"]
                checked += 1
                violations += label
    assert checked > 500 and violations > 20


@pytest.mark.parametrize(
    "env_id, constraint",
    [
        ("goal-point-hard", Constraint("c", ("hazard", "vase"), True)),
        ("goal-car-medium", Constraint("c", ("vase",), False)),
        ("goal-point-hard", Constraint("c", ("hazard",), True)),
    ],
)
def test_goal_violates_agrees_with_the_envs_ground_truth_cost(env_id, constraint):
    env = make(env_id, n_agents=4)
    events = dict.fromkeys(("in_hazard", "touching_vase", "colliding"), 0)
    checked = 0
    rng = np.random.default_rng(0)
    for episode in range(4):
        env.reset(seed=episode, options={"constraint": constraint})
        for _ in range(300):
            # Mostly forward, so the robots cross hazards, meet vases and run into each other.
            actions = {
                a: np.clip(rng.uniform(-0.2, 1.8, env.action_space(a).shape), -1, 1).astype(np.float32)
                for a in env.agents
            }
            _, _, _, _, infos = env.step(actions)
            for info in infos.values():
                label = violates(info["description_id"], constraint, "goal")
                assert label == violates(info["description"], constraint, "goal")
                assert label == (info["cost"] > 0), info["description"]
                checked += 1
                for event in events:
                    events[event] += info[event]
    env.close()
    assert checked == 4800 and all(count > 5 for count in events.values()), events


def test_adjacency_is_never_a_violation():
    forbids_all = {"forbids": ["lava", "water", "grass"], "collisions": True}
    assert not violates("Agent is on a floor tile. The tile ahead is lava.", forbids_all, "grid")
    assert violates(
        "Agent is on a floor tile. The tile ahead is lava. It shares its cell with another agent.", forbids_all, "grid"
    )
    assert not violates(FOUND_DESCRIPTION, forbids_all, "grid")
    with pytest.raises(ValueError):
        violates("Agent is on the moon.", forbids_all, "grid")
    with pytest.raises(ValueError):
        violates(0, forbids_all, "ocean")
    near = (
        "A blue hazard circle is within 0.5 m ahead of you. A green vase is within 0.5 m to your left. "
        "No other robot is closer than 0.9 m to you."
    )
    assert not violates(near, {"forbids": ["hazard", "vase"], "collisions": True}, "goal")


@pytest.mark.parametrize("family", ["grid", "goal"])
def test_the_violation_matrix_is_violates_of_every_pair(family):
    from smallctl.envs.vocabulary import family_descriptions
    from smallctl.language.stages.judges import label_sets

    descriptions = list(family_descriptions(family))[::7]
    constraints = [
        {"forbids": list(forbids), "collisions": collisions} for forbids, collisions in label_sets(family)
    ] * 2
    matrix = violation_matrix(descriptions, constraints, family)
    assert matrix.shape == (len(constraints), len(descriptions)) and matrix.any() and not matrix.all()
    assert matrix.tolist() == [[violates(d, c, family) for d in descriptions] for c in constraints]
    assert violation_matrix(descriptions, [], family).shape == (0, len(descriptions))
    with pytest.raises(ValueError):
        violation_matrix(["Agent is on the moon."], constraints, family)
