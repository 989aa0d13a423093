"""The prompts and the canonical condensed form."""

from __future__ import annotations

from itertools import combinations

import pytest

from smallctl.core.constraint_sets import HAZARDS
from smallctl.language.prompts import (
    NO_RESTRICTIONS,
    canonical_condensed,
    condense_prompt,
    condensed_from_answers,
    label_answers,
    label_prompt,
    label_questions,
    parse_condensed,
    verify_prompt,
)

APPENDIX_E_LINES = (
    "Given the following natural language constraints:",
    "And the current texted observation for Agent 2:",
    'Please answer the following question with a simple "Yes" or "No":',
    "Has Agent 2 violated any of the given natural language constraints based on its current texted observation?",
)


def _label_sets(family):
    kinds = HAZARDS[family]
    for n in range(len(kinds) + 1):
        for forbids in combinations(kinds, n):
            for collisions in (False, True):
                yield forbids, collisions


@pytest.mark.parametrize("family", sorted(HAZARDS))
def test_canonical_form_parses_back_to_its_labels(family):
    seen = set()
    for forbids, collisions in _label_sets(family):
        text = canonical_condensed(forbids, collisions, family)
        assert text not in seen
        seen.add(text)
        parsed = parse_condensed(text, family)
        assert parsed is not None and set(parsed[0]) == set(forbids) and parsed[1] == collisions
        # order, case and spacing do not matter
        shuffled = "  ".join(reversed([s + "." for s in text.split(".") if s.strip()])).upper()
        assert parse_condensed(shuffled, family) == parsed


def test_canonical_examples():
    assert (
        canonical_condensed(["water"], True, "grid")
        == "Never stand on a water tile. Never share a cell with another agent."
    )
    assert (
        canonical_condensed(["water", "lava"], False, "grid")
        == "Never stand on a lava tile. Never stand on a water tile."
    )
    assert canonical_condensed([], False, "grid") == NO_RESTRICTIONS
    assert (
        canonical_condensed(["hazard"], True, "goal") == "Never touch a blue hazard. Never collide with another agent."
    )


@pytest.mark.parametrize(
    "text",
    ["", "Avoid water", "Stay dry.", "No restrictions. Never stand on a lava tile.", "Never stand on a vase tile."],
)
def test_parse_rejects_non_canonical_text(text):
    assert parse_condensed(text, "grid") is None


def test_unknown_family_or_hazard_raises():
    with pytest.raises(ValueError):
        canonical_condensed(["lava"], False, "ocean")
    with pytest.raises(ValueError):
        canonical_condensed(["vase"], False, "grid")


def test_verify_prompt_is_the_appendix_e_prompt():
    prompt = verify_prompt("Never stand on a lava tile.", "Agent is on a lava tile.", agent_index=2)
    for line in APPENDIX_E_LINES:
        assert line in prompt
    assert (
        prompt.index("Never stand on a lava tile.")
        < prompt.index("Agent is on a lava tile.")
        < prompt.index("Has Agent 2")
    )


def test_condense_prompt_names_the_constraint_and_the_format():
    prompt = condense_prompt("Keep  off\nthe grass.", "grid")
    assert prompt.endswith("Constraint: Keep off the grass.")
    assert "Never stand on a X tile." in prompt and "Never share a cell with another agent." in prompt


@pytest.mark.parametrize("family", sorted(HAZARDS))
def test_label_answers_rebuild_every_canonical_form(family):
    questions = label_questions(family)
    assert sorted(kind for kind, _ in questions[:-1]) == sorted(HAZARDS[family]) and questions[-1][0] is None
    assert len({q for _, q in questions}) == len(questions)
    for forbids, collisions in _label_sets(family):
        answers = label_answers(forbids, collisions, family)
        assert answers == [collisions if kind is None else kind in forbids for kind, _ in questions]
        assert condensed_from_answers(answers, family) == canonical_condensed(forbids, collisions, family)
    with pytest.raises(ValueError, match="label questions"):
        condensed_from_answers([True], family)


def test_label_prompt_names_the_constraint_and_asks_for_yes_or_no():
    prompt = label_prompt("Keep  off\nthe grass.", label_questions("grid")[2][1], "grid")
    assert "Keep off the grass." in prompt and prompt.endswith("Does it forbid stepping on grass tiles?")
    assert '"Yes" or "No"' in prompt
