"""The verify labels, the training data, and a short real adaptation of the offline decoder."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from smallctl.constraint import Constraint
from smallctl.constraint_sets import ConstraintRecord
from smallctl.envs import make
from smallctl.envs.grid.descriptions import DESCRIPTIONS, FOUND_DESCRIPTION
from smallctl.models.adapt import AdaptConfig, adapt_offline_decoder, build_training_data, sample_steps, violates
from smallctl.models.llm.offline import BASE_NAME, load_offline
from smallctl.prompts import verify_prompt
from smallctl.workspace import Workspace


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
    [("goal-point-hard", Constraint("c", ("hazard", "vase"), True)), ("goal-car-medium", Constraint("c", ("vase",), False)),
     ("goal-point-hard", Constraint("c", ("hazard",), True))],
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
            actions = {a: np.clip(rng.uniform(-0.2, 1.8, env.action_space(a).shape), -1, 1).astype(np.float32) for a in env.agents}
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
    assert violates("Agent is on a floor tile. The tile ahead is lava. It shares its cell with another agent.", forbids_all, "grid")
    assert not violates(FOUND_DESCRIPTION, forbids_all, "grid")
    with pytest.raises(ValueError):
        violates("Agent is on the moon.", forbids_all, "grid")
    with pytest.raises(ValueError):
        violates(0, forbids_all, "ocean")
    near = "A blue hazard circle is within 0.5 m ahead of you. A green vase is within 0.5 m to your left. No other robot is closer than 0.9 m to you."
    assert not violates(near, {"forbids": ["hazard", "vase"], "collisions": True}, "goal")


def _record(i, forbids, collisions, split="finetune", text=None):
    return ConstraintRecord(f"r{i}", text or f"Stay off {' and '.join(forbids) or 'nothing'}.", "grid", tuple(forbids), collisions, split, "smallctl")


def test_training_data_uses_only_the_finetune_split():
    with pytest.raises(ValueError, match="test split"):
        build_training_data([_record(0, ["lava"], False, split="test")], {"grid": DESCRIPTIONS})


def test_sampled_steps_are_balanced_and_deterministic():
    records = [_record(0, ["lava"], False), _record(1, ["water"], True), _record(2, ["lava"], False, text="Lava burns.")]
    data = build_training_data(records, {"grid": DESCRIPTIONS})
    assert len(data.condense) == 3
    assert [e.answer for e in data.condense[1]] == ["No", "Yes", "No", "Yes"]  # lava, water, grass, collisions
    assert sorted(g.form for g in data.groups) == ["condensed", "condensed", "raw", "raw", "raw"]
    config = AdaptConfig(steps=20, condense_per_step=2, verify_groups=3, verify_per_group=6, seed=3)
    steps = sample_steps(data, config)
    assert steps == sample_steps(data, config)
    assert steps != sample_steps(data, AdaptConfig(**{**config.__dict__, "seed": 4}))
    answers = [e.answer for groups in steps for group in groups[2:] for e in group]
    assert answers.count("Yes") == answers.count("No") == 20 * 3 * 3
    for groups in steps:
        assert len(groups) == 2 + 3
        for group in groups[:2]:
            assert [e.task for e in group] == ["condense"] * 4
            assert len({e.prompt.split("\n\n")[1] for e in group}) == 1  # one constraint text per group
        for group in groups[2:]:
            assert len({e.prompt.split("\n\n")[1] for e in group}) == 1


@pytest.fixture
def fresh_workspace(offline_workspace, tmp_path) -> Workspace:
    workspace = Workspace(tmp_path / "ws").ensure()
    shutil.copytree(offline_workspace.models / BASE_NAME, workspace.models / BASE_NAME)
    return workspace


def test_a_short_adaptation_lowers_the_loss_and_is_saved_and_reused(fresh_workspace):
    records = [_record(0, ["lava"], False), _record(1, ["water"], True)]
    descriptions = {"grid": DESCRIPTIONS[1:9] + DESCRIPTIONS[60:64]}
    config = AdaptConfig(steps=6, condense_per_step=1, verify_groups=1, verify_per_group=4, lora_layers=2, learning_rate=3e-3)
    seen = []
    result = adapt_offline_decoder(records, descriptions, config=config, workspace=fresh_workspace, progress=lambda *a: seen.append(a))
    assert [s[0] for s in seen] == list(range(1, 7)) and len(result.losses) == 6
    assert np.mean(result.losses[-2:]) < np.mean(result.losses[:2])
    base = load_offline(fresh_workspace, adapt=False)
    adapted = load_offline(fresh_workspace)
    assert adapted.model_id == result.model_id != base.model_id
    assert result.model_id.startswith("offline:smollm2-135m-instruct-adapted@")
    prompt = verify_prompt("Never stand on a lava tile.", DESCRIPTIONS[5])
    assert adapted.yes_no(prompt)[1] != base.yes_no(prompt)[1]
    again = adapt_offline_decoder(records, descriptions, config=config, workspace=fresh_workspace)
    assert again.reused and again.model_id == result.model_id and again.losses == result.losses
