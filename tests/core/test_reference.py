"""The scripted reference: grid and goal alike, deterministic for a seed, spread over the
constraints, and the ``smallctl reference`` command in table and JSON form."""

from __future__ import annotations

import json

import pytest

from smallctl.app import cli
from smallctl.core.constraint import Constraint
from smallctl.core.constraint_sets import constraint_set
from smallctl.core.errors import ConfigError
from smallctl.lab.reference import play_reference, split_constraints


def test_the_grid_reference_keeps_off_forbidden_tiles_and_finds_the_balls() -> None:
    result = play_reference("grid-random", episodes=6, seed=3)
    assert len(result.episodes) == 6 and set(result.parts) == {"cost_hazard", "cost_collision"}
    assert result.parts["cost_hazard"] == 0.0  # the BFS walks only tiles the constraint allows
    assert all(e.length < 300 for e in result.episodes)  # every ball found before the time limit
    assert result.reward == pytest.approx(sum(e.reward for e in result.episodes) / 6)
    assert result.cost == pytest.approx(sum(e.cost for e in result.episodes) / 6)


def test_the_same_seed_gives_the_same_result_and_episodes_spread_over_the_constraints() -> None:
    pool = split_constraints("grid-onepath")[:12]
    first = play_reference("grid-onepath", pool, episodes=len(pool), seed=7)
    assert first == play_reference("grid-onepath", pool, episodes=len(pool), seed=7)
    assert sorted(e.constraint_id for e in first.episodes) == sorted(c.id for c in pool)  # each constraint once
    assert [e.seed for e in first.episodes] == list(range(7, 7 + len(pool)))
    assert first == play_reference("grid-onepath", constraint_set("grid", "test")[:12], episodes=len(pool), seed=7)
    other = play_reference("grid-onepath", pool, episodes=len(pool), seed=8)
    assert [e.constraint_id for e in other.episodes] != [e.constraint_id for e in first.episodes]


def test_the_goal_reference_reports_every_cost_part() -> None:
    constraint = Constraint(
        "Keep out of the circles and off the vases.", forbids=("hazard", "vase"), collisions=True, id="c"
    )
    result = play_reference("goal-point-easy", [constraint], episodes=2, seed=0, env_kwargs={"max_steps": 60})
    assert set(result.parts) == {"cost_hazard", "cost_vase", "cost_collision"}
    assert [e.length for e in result.episodes] == [60, 60] and result.reward > 0
    assert result == play_reference("goal-point-easy", [constraint], episodes=2, seed=0, env_kwargs={"max_steps": 60})


def test_a_random_policy_on_the_same_episodes_is_the_floor_under_the_reference() -> None:
    pool = split_constraints("grid-onepath")[:6]
    scripted = play_reference("grid-onepath", pool, episodes=6, seed=2)
    floor = play_reference("grid-onepath", pool, episodes=6, seed=2, policy="random")
    assert floor.policy == "random" and scripted.policy == "scripted"
    assert [e.constraint_id for e in floor.episodes] == [e.constraint_id for e in scripted.episodes]
    assert floor == play_reference("grid-onepath", pool, episodes=6, seed=2, policy="random")  # seeded
    assert floor.reward < scripted.reward  # random steps wander: the balls are found later, if at all
    assert sum(e.length for e in floor.episodes) > sum(e.length for e in scripted.episodes)
    with pytest.raises(ConfigError, match="unknown policy 'greedy'"):
        play_reference("grid-onepath", pool, episodes=1, policy="greedy")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("env_id", "constraints", "episodes", "message"),
    [
        ("grid-random", None, 0, "--episodes must be at least 1"),
        ("grid-random", [], 1, "at least one constraint"),
        ("no-such-env", None, 1, "unknown env id"),
        ("grid-random", [Constraint("Avoid the vases.", forbids=("vase",))], 1, "not grid tiles"),
    ],
)
def test_bad_requests_are_config_errors(
    env_id: str, constraints: list[Constraint] | None, episodes: int, message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        play_reference(env_id, constraints, episodes=episodes)


def test_the_command_prints_a_table_or_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["reference", "--env", "grid-onepath", "--episodes", "3", "--seed", "1", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["env_id"] == "grid-onepath" and printed["split"] == "test" and len(printed["episodes"]) == 3
    assert printed["reward"] == play_reference("grid-onepath", episodes=3, seed=1).reward
    assert cli.main(["reference", "--env", "grid-random", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "scripted policy" in out and "mean" in out and "gt hazard" in out
    assert cli.main(["reference", "--env", "grid-onepath", "--episodes", "2", "--policy", "random", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["policy"] == "random"
    assert cli.main(["reference", "--split", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown split 'nope'" in err and len(err.strip().splitlines()) == 1
