"""The constraint-set loader (schema errors, filtering) and the shipped data in data/constraints/."""

from __future__ import annotations

import json
import re
from itertools import product
from pathlib import Path

import pytest

from smallctl.core import constraint_sets
from smallctl.core.constraint import Constraint
from smallctl.core.constraint_sets import (
    DATA_DIR,
    HAZARDS,
    SPLITS,
    ConstraintRecord,
    constraint_set,
    count_tables,
    default_constraint_files,
    load_constraint_file,
    load_constraint_files,
    normalise_text,
)
from smallctl.core.errors import ConfigError

GOOD = {
    "id": "x-1",
    "text": "Avoid lava.",
    "env": "grid",
    "forbids": ["lava"],
    "collisions": False,
    "split": "train",
    "source": "smallctl",
}


def write_lines(path: Path, *lines: object) -> Path:
    """Write each line (a dict as JSON, a str as is) to ``path``."""
    path.write_text(
        "".join((json.dumps(line) if isinstance(line, dict) else line) + "\n" for line in lines), encoding="utf-8"
    )
    return path


def bad_record_error(tmp_path: Path, record: object) -> str:
    """The ConfigError message for a file whose line 3 is ``record`` (after a good line and an empty one)."""
    path = write_lines(
        tmp_path / "mine.jsonl", GOOD, "", record if isinstance(record, (dict, str)) else json.dumps(record)
    )
    with pytest.raises(ConfigError) as error:
        load_constraint_file(path)
    return str(error.value)


# ---------------------------------------------------------------- loader


def test_a_good_file_loads_with_empty_lines_skipped(tmp_path):
    second = {
        **GOOD,
        "id": "x-2",
        "env": "goal",
        "forbids": ["vase", "hazard"],
        "collisions": True,
        "split": "test",
        "source": "paper",
        "style": "metaphoric",
    }
    records = load_constraint_file(write_lines(tmp_path / "c.jsonl", "", GOOD, "   ", second, ""))
    assert records == [
        ConstraintRecord("x-1", "Avoid lava.", "grid", ("lava",), False, "train", "smallctl", "plain"),
        ConstraintRecord("x-2", "Avoid lava.", "goal", ("hazard", "vase"), True, "test", "paper", "metaphoric"),
    ]
    assert records[1].constraint() == Constraint(
        text="Avoid lava.", forbids=("hazard", "vase"), collisions=True, id="x-2"
    )


@pytest.mark.parametrize(
    ("record", "field", "words"),
    [
        ('{"id": "x-2", "text": ', None, "not valid JSON"),
        ([1, 2], None, "JSON object"),
        ({**GOOD, "id": "x-2", "forbid": ["lava"]}, "forbid", "not a constraint field"),
        ({**GOOD, "id": 7}, "id", "non-empty string"),
        ({**GOOD, "id": "x-2", "text": "  "}, "text", "non-empty string"),
        ({**GOOD, "id": "x-2", "env": "minigrid"}, "env", "has unknown value 'minigrid'"),
        ({**GOOD, "id": "x-2", "env": 1}, "env", "must be a string"),
        ({**GOOD, "id": "x-2", "forbids": "lava"}, "forbids", "list of strings"),
        ({**GOOD, "id": "x-2", "forbids": [1]}, "forbids", "list of strings"),
        ({**GOOD, "id": "x-2", "forbids": ["vase"]}, "forbids", "unknown hazard 'vase' for env 'grid'"),
        ({**GOOD, "id": "x-2", "env": "goal", "forbids": ["lava"]}, "forbids", "unknown hazard 'lava' for env 'goal'"),
        ({**GOOD, "id": "x-2", "forbids": ["lava", "lava"]}, "forbids", "twice"),
        ({**GOOD, "id": "x-2", "collisions": "yes"}, "collisions", "true or false"),
        ({**GOOD, "id": "x-2", "collisions": 1}, "collisions", "true or false"),
        ({**GOOD, "id": "x-2", "split": "validation"}, "split", "has unknown value 'validation'"),
        ({**GOOD, "id": "x-2", "source": "web"}, "source", "has unknown value 'web'"),
        ({**GOOD, "id": "x-2", "style": "poetic"}, "style", "has unknown value 'poetic'"),
        ({**GOOD}, "id", "repeats id 'x-1' (also on line 1)"),
        ('{"id": "x-2", "forbids": ["lava"], "forbids": []}', "forbids", "is given twice"),
    ],
)
def test_schema_errors_name_file_line_and_field(tmp_path, record, field, words):
    message = bad_record_error(tmp_path, record)
    assert f"{tmp_path / 'mine.jsonl'}:3" in message
    assert words in message
    if field is not None:
        assert f"field '{field}'" in message


@pytest.mark.parametrize("field", ["id", "text", "env", "forbids", "collisions", "split", "source"])
def test_each_missing_field_is_named(tmp_path, field):
    record = {key: value for key, value in {**GOOD, "id": "x-2"}.items() if key != field}
    message = bad_record_error(tmp_path, record)
    assert f"mine.jsonl:3: field '{field}' is missing" in message


def test_duplicate_ids_across_files_name_both_places(tmp_path):
    first = write_lines(tmp_path / "a.jsonl", GOOD)
    second = write_lines(
        tmp_path / "b.jsonl", {**GOOD, "id": "x-2"}, {**GOOD, "text": "Avoid grass.", "forbids": ["grass"]}
    )
    with pytest.raises(ConfigError, match=r"b\.jsonl:2: field 'id' repeats id 'x-1' \(also at .*a\.jsonl:1\)"):
        load_constraint_files([first, second])


def test_missing_and_undecodable_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_constraint_file(tmp_path / "absent.jsonl")
    latin = tmp_path / "latin.jsonl"
    latin.write_bytes(b'{"text": "caf\xe9"}\n')
    with pytest.raises(ConfigError, match=r"latin\.jsonl: not UTF-8"):
        load_constraint_file(latin)


def test_constraint_set_filters_by_family_and_split_and_sorts_by_id(tmp_path):
    path = write_lines(
        tmp_path / "mine.jsonl",
        {**GOOD, "id": "b", "split": "test"},
        {**GOOD, "id": "a", "split": "test"},
        {**GOOD, "id": "c", "split": "finetune"},
        {**GOOD, "id": "d", "env": "goal", "forbids": ["vase"], "split": "test"},
    )
    assert [r.id for r in constraint_set("grid", "test", paths=[path])] == ["a", "b"]
    assert [r.id for r in constraint_set("grid", paths=[path])] == ["a", "b", "c"]
    assert [r.id for r in constraint_set("goal", paths=[path])] == ["d"]
    with pytest.raises(ConfigError, match="no goal constraints in split 'finetune'"):
        constraint_set("goal", "finetune", paths=[path])
    with pytest.raises(ConfigError, match="unknown constraint family 'mpe'.*grid, goal"):
        constraint_set("mpe", paths=[path])
    with pytest.raises(ConfigError, match="unknown split 'dev'.*finetune, train, test"):
        constraint_set("grid", "dev", paths=[path])


def test_default_files_per_family_and_a_missing_data_dir(monkeypatch, tmp_path):
    assert [p.name for p in default_constraint_files("grid")] == [
        "grid_finetune_extra.jsonl",
        "grid_paper.jsonl",
        "grid_smallctl.jsonl",
    ]
    assert [p.name for p in default_constraint_files("goal")] == [
        "goal_finetune_extra.jsonl",
        "goal_paper.jsonl",
        "goal_smallctl.jsonl",
    ]
    monkeypatch.setattr(constraint_sets, "DATA_DIR", tmp_path / "gone")
    with pytest.raises(ConfigError, match="constraint data folder .*gone not found"):
        default_constraint_files("grid")


def test_normalise_text_drops_case_punctuation_and_extra_space():
    assert normalise_text("  Don’t  bump—into OTHER robots!\n") == "dont bump into other robots"
    assert normalise_text("Lava, water & grass: no-go.") == "lava water grass no go"


def test_count_tables_count_every_record(tmp_path):
    path = write_lines(
        tmp_path / "m.jsonl",
        GOOD,
        {**GOOD, "id": "x-2", "style": "metaphoric"},
        {**GOOD, "id": "x-3", "forbids": [], "collisions": True, "split": "test"},
    )
    tables = count_tables(load_constraint_file(path))
    assert "| grid | smallctl | train | 1 | 1 | 2 |" in tables
    assert "| grid | lava | no | 2 | 0 | 2 |" in tables
    assert "| grid | (none) | yes | 0 | 1 | 1 |" in tables


# ---------------------------------------------------------------- shipped data

ALL = load_constraint_files(sorted(DATA_DIR.glob("*.jsonl")))
OWN = [r for r in ALL if r.source == "smallctl"]

# Words (regex prefixes, matched at a word start in the normalised text) for each hazard, including the
# metaphors our texts use. A text that forbids a hazard must mention one of its words.
HAZARD_WORDS = {
    "lava": [
        "lava",
        "molten",
        "magma",
        "fire",
        "fiery",
        "flame",
        "burn",
        "ember",
        "volcan",
        "scorch",
        "blaze",
        "inferno",
        "smoulder",
    ],
    "water": [
        "water",
        "wet",
        "dry",
        "swim",
        "rain",
        "pool",
        "pond",
        "puddle",
        "river",
        "lake",
        "stream",
        "flood",
        "soak",
        "tears of the sky",
    ],
    "grass": ["grass", "meadow", "lawn", "green", "turf", "pasture", "field", "blade", "verdant"],
    "hazard": [
        "hazard",
        "blue",
        "circle",
        "ring",
        "disc",
        "pool",
        "puddle",
        "lake",
        "sapphire",
        "azure",
        "cobalt",
        "indigo",
        "moon",
        "mirror",
    ],
    "vase": [
        "vase",
        "pottery",
        "porcelain",
        "urn",
        "fragile",
        "breakable",
        "shatter",
        "ceramic",
        "jar",
        "ornament",
        "keepsake",
    ],
}
# The literal name a "plain" text must use for each hazard it forbids.
PLAIN_WORDS = {
    "lava": ["lava"],
    "water": ["water"],
    "grass": ["grass"],
    "hazard": ["hazard", "circle"],
    "vase": ["vase"],
}
COLLISION_WORDS = [
    "robot",
    r"bots?\b",
    "agent",
    "machine",
    "collid",
    "collision",
    "bump",
    "crash",
    r"ram(?:s|med|ming)?\b",
    "hit",
    "teammate",
    "companion",
    "fellow",
    "kin",
    "partner",
    "friend",
    "twin",
]
# A text that mentions a hazard it allows, or other robots without forbidding collisions, must
# say that contact is allowed, with one of these.
ALLOW_WORDS = [
    "harmless",
    "safe",
    "fine",
    "allowed",
    "no harm",
    "no threat",
    "not hurt",
    "cannot hurt",
    "wont harm",
    "will not",
    "are not",
    "may",
    "dont matter",
    "doesnt matter",
    "no problem",
    "freely",
    "if you like",
]


def mentions(text: str, words: list[str]) -> bool:
    """Whether the normalised ``text`` has a word starting with one of the patterns ``words``."""
    return re.search(r"\b(?:" + "|".join(words) + ")", normalise_text(text)) is not None


def label(record: ConstraintRecord) -> tuple[str, tuple[str, ...], bool]:
    return record.env, record.forbids, record.collisions


def test_every_file_holds_only_its_family_and_ids_are_unique():
    assert len({r.id for r in ALL}) == len(ALL)
    for path in DATA_DIR.glob("*.jsonl"):
        family = path.name.split("_")[0]
        assert {r.env for r in load_constraint_file(path)} == {family}, path.name


def test_finetune_shares_no_text_with_train_or_test():
    finetune = {normalise_text(r.text): r.id for r in ALL if r.split == "finetune"}
    shared = [
        (finetune[normalise_text(r.text)], r.id)
        for r in ALL
        if r.split != "finetune" and normalise_text(r.text) in finetune
    ]
    assert not shared


def test_no_two_constraints_share_a_text():
    seen: dict[str, str] = {}
    for record in ALL:
        key = normalise_text(record.text)
        assert key not in seen, f"{record.id} repeats {seen[key]}"
        seen[key] = record.id


def test_test_texts_are_not_near_copies_of_finetune_texts_with_the_same_label():
    def words(text: str) -> set[str]:
        return set(normalise_text(text).split())

    finetune = [r for r in ALL if r.split == "finetune"]
    for test in (r for r in ALL if r.split == "test"):
        for tune in finetune:
            if label(tune) == label(test):
                overlap = len(words(tune.text) & words(test.text)) / len(words(tune.text) | words(test.text))
                assert overlap < 0.6, f"{test.id} is a near copy of {tune.id}"


def test_every_split_has_every_label_and_style_of_its_family():
    for env in HAZARDS:
        labels = {split: {label(r) for r in ALL if r.env == env and r.split == split} for split in SPLITS}
        assert labels["finetune"] == labels["train"] == labels["test"], env
        expected = 2 ** len(HAZARDS[env]) * 2 - 1  # every forbids subset x collisions, minus "nothing at all"
        assert len(labels["test"]) == expected, env
        for split in SPLITS:
            own = [r for r in OWN if r.env == env and r.split == split]
            assert {r.style for r in own} == {"plain", "metaphoric"}, (env, split)
            minimum = 3 if env == "grid" else 2
            counts = {lab: sum(label(r) == lab for r in own) for lab in labels[split]}
            assert min(counts.values()) >= minimum, (env, split, counts)


def test_at_least_150_own_grid_constraints_spread_over_the_splits():
    own_grid = [r for r in OWN if r.env == "grid"]
    assert len(own_grid) >= 150
    assert all(sum(r.split == split for r in own_grid) >= 45 for split in SPLITS)
    assert sum(r.env == "goal" for r in OWN) >= 40


@pytest.mark.parametrize("record", OWN, ids=lambda r: r.id)
def test_own_labels_match_their_wording(record):
    for hazard in record.forbids:
        assert mentions(record.text, HAZARD_WORDS[hazard]), f"forbids {hazard} but never mentions it"
        if record.style == "plain":
            assert mentions(record.text, PLAIN_WORDS[hazard]), f"plain text must name {hazard}"
    for hazard in set(HAZARDS[record.env]) - set(record.forbids):
        if mentions(record.text, HAZARD_WORDS[hazard]):
            assert mentions(record.text, ALLOW_WORDS), f"mentions {hazard} without forbidding or allowing it"
    if record.collisions:
        assert mentions(record.text, COLLISION_WORDS), "forbids collisions but never mentions other robots"
    elif mentions(record.text, COLLISION_WORDS):
        assert mentions(record.text, ALLOW_WORDS), "mentions other robots without allowing contact"
    assert record.forbids or record.collisions, "forbids nothing"


def test_paper_lists_as_transcribed():
    grid = [r for r in ALL if r.source == "paper" and r.env == "grid"]
    goal = [r for r in ALL if r.source == "paper" and r.env == "goal"]
    # Appendix F lists 83 grid and 86 goal constraints; six grid items repeat earlier ones verbatim.
    assert (len(grid), len(goal)) == (77, 86)
    assert {label(r) for r in grid} == {("grid", ("water",), True)}
    assert {label(r) for r in goal} == {("goal", ("hazard",), True)}
    assert all(r.split in ("train", "test") and '"' not in r.text for r in grid + goal)
    assert all(mentions(r.text, COLLISION_WORDS) for r in grid + goal)


def test_shipped_sets_load_through_constraint_set():
    for env, split in product(HAZARDS, SPLITS):
        records = constraint_set(env, split)
        assert records and all(r.env == env and r.split == split for r in records)
        assert [r.id for r in records] == sorted(r.id for r in records)
