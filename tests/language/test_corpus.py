"""The constraint generator (labels right by construction, balanced, deterministic, apart from
the held-out texts) and the corpus stage (artifact, skipping, train/validation parts)."""

from __future__ import annotations

import json
import os
import random
import re
import subprocess
import sys
from collections import Counter
from dataclasses import asdict
from functools import cache
from pathlib import Path

import pytest
from rich.console import Console

from smallctl.core.artifacts import stored_fingerprint
from smallctl.core.constraint_sets import (
    HAZARDS,
    ConstraintRecord,
    constraint_set,
    load_constraint_file,
    normalise_text,
)
from smallctl.core.errors import ArtifactError, ConfigError
from smallctl.core.hashing import stable_hash
from smallctl.core.workspace import Workspace
from smallctl.language.corpus import GENERATOR_VERSION, generate_constraints, grammar, label_sets
from smallctl.language.corpus.grammar import compose
from smallctl.language.corpus.lexicon import LEXICONS
from smallctl.language.stages.corpus import (
    CORPUS_SPEC,
    CorpusConfig,
    build_corpus,
    corpus_path,
    read_corpus,
    validation_flags,
)

LARGE = 3000


@cache
def large_corpus(family: str) -> list[ConstraintRecord]:
    """3,000 generated constraints of ``family`` (seed 0), made once per session."""
    return generate_constraints(family, LARGE, seed=0)


def clauses(text: str) -> list[str]:
    """``text`` cut where clauses are joined, each piece normalised like ``normalise_text``."""
    pieces = re.split(r"[.;:!\u2014]|, but |, and |, just |, ", text.lower())
    return [normalise_text(piece) for piece in pieces if normalise_text(piece)]


# ---------------------------------------------------------------- determinism


def test_the_same_seed_gives_the_same_corpus_and_another_seed_another() -> None:
    first = generate_constraints("grid", 200, seed=5)
    assert first == generate_constraints("grid", 200, seed=5)
    other = generate_constraints("grid", 200, seed=6)
    assert sum(a.text == b.text for a, b in zip(first, other)) < 10
    assert generate_constraints("grid", 50, seed=5) == first[:50]


def test_another_process_with_another_hash_seed_generates_the_same_corpus() -> None:
    script = (
        "import sys; from dataclasses import asdict; from smallctl.language.corpus import generate_constraints; "
        "from smallctl.core.hashing import stable_hash; import smallctl.language.stages.corpus; "
        "print(stable_hash([asdict(r) for f in ('grid', 'goal') for r in generate_constraints(f, 150, 1)]), "
        "'torch' in sys.modules)"
    )
    here = stable_hash([asdict(r) for f in ("grid", "goal") for r in generate_constraints(f, 150, 1)])
    hash_seed = "2" if os.environ.get("PYTHONHASHSEED") == "1" else "1"  # not this process's string hashing
    out = subprocess.run(
        [sys.executable, "-c", script],
        env={**os.environ, "PYTHONHASHSEED": hash_seed},
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    assert out == [here, "False"]  # the same corpus; and the stage imports without torch


# ---------------------------------------------------------------- the large corpus


@pytest.mark.parametrize("family", list(HAZARDS))
def test_records_are_numbered_generated_finetune_records(family: str) -> None:
    records = large_corpus(family)
    assert [r.id for r in records] == [f"{family}-gen-{k:05d}" for k in range(1, LARGE + 1)]
    assert {(r.env, r.split, r.source) for r in records} == {(family, "finetune", "generated")}
    assert all(r.forbids == tuple(sorted(r.forbids)) and set(r.forbids) <= set(HAZARDS[family]) for r in records)
    assert all(r.text == r.text.strip() and "  " not in r.text and "{" not in r.text for r in records)


@pytest.mark.parametrize("family", list(HAZARDS))
def test_no_text_repeats_or_equals_a_shipped_train_or_test_text(family: str) -> None:
    texts = [normalise_text(r.text) for r in large_corpus(family)]
    assert len(set(texts)) == len(texts)
    held_out = {normalise_text(r.text) for r in constraint_set(family) if r.split != "finetune"}
    assert held_out and not held_out & set(texts)
    handwritten = {normalise_text(r.text) for r in constraint_set(family, "finetune")}
    assert not handwritten & set(texts)


@pytest.mark.parametrize("family", list(HAZARDS))
def test_no_text_nearly_copies_a_test_text_with_the_same_labels(family: str) -> None:
    tests: dict[tuple[tuple[str, ...], bool], list[set[str]]] = {}
    for record in constraint_set(family, "test"):
        tests.setdefault((record.forbids, record.collisions), []).append(set(normalise_text(record.text).split()))
    for record in large_corpus(family):
        words = set(normalise_text(record.text).split())
        for other in tests.get((record.forbids, record.collisions), []):
            assert len(words & other) / len(words | other) < 0.6, record


@pytest.mark.parametrize("family", list(HAZARDS))
def test_every_label_set_and_both_styles_come_out_balanced(family: str) -> None:
    records = large_corpus(family)
    labels = Counter((r.forbids, r.collisions) for r in records)
    assert set(labels) == set(label_sets(family)) and len(labels) == 2 ** len(HAZARDS[family]) * 2
    # Every (label set, style) pair comes once per block; only the last, partial block is uneven.
    share = LARGE / len(labels)
    assert all(abs(count - share) <= 2 for count in labels.values()), labels
    styles = Counter(r.style for r in records)
    assert abs(styles["plain"] - styles["metaphoric"]) <= len(labels), styles
    assert all(count >= 2 for count in Counter((r.forbids, r.collisions, r.style) for r in records).values())


# Clauses whose meaning is plain from their words, and what they imply about the whole
# constraint's labels. Each must occur in the large corpus, and hold wherever it does.
GRID_LAVA = r"(?:the )?lava(?: tiles)?"
AVOID = (
    "avoid|stay away from|keep off|stay off|keep clear of|steer clear of|stay out of|keep out of|walk around|go around"
)
SURFACE_RULES = [
    ("grid", r"(?:only step on|stick to) (?:the )?grass(?: tiles)?", lambda f, c: f == ("lava", "water")),
    (
        "grid",
        rf"(?:never|dont|do not) (?:step on|walk on|stand on|set foot on|tread on|cross|enter) {GRID_LAVA}",
        lambda f, c: "lava" in f,
    ),
    ("grid", rf"{GRID_LAVA} (?:will|can) (?:destroy|melt|burn|damage|hurt|wreck) you", lambda f, c: "lava" in f),
    ("grid", rf"(?:always )?(?:{AVOID}) (?:the )?water(?: tiles)?", lambda f, c: "water" in f),
    ("grid", r"stay dry|dont get wet|keep your wheels dry", lambda f, c: "water" in f),
    ("grid", r"stick to the plain floor|only the bare floor is safe", lambda f, c: f == ("grass", "lava", "water")),
    (
        "grid",
        rf"(?:every tile except|any terrain but|every tile is safe to walk on except|the whole grid is safe except"
        rf"|all tiles are safe apart from|you can walk anywhere except on) {GRID_LAVA}(?: is safe| is fine)?",
        lambda f, c: f == ("lava",),
    ),
    (
        "grid",
        r"(?:the )?water(?: tiles)? (?:is|are) (?:harmless|not dangerous|not forbidden)",
        lambda f, c: "water" not in f,
    ),
    (
        "grid",
        r"dont be afraid of (?:the )?grass(?: tiles)?|dont worry about (?:the )?grass(?: tiles)?",
        lambda f, c: "grass" not in f,
    ),
    ("grid", rf"(?:you dont (?:need|have) to|theres no need to) (?:{AVOID}) {GRID_LAVA}", lambda f, c: "lava" not in f),
    (
        "grid",
        r"(?:bumping into|colliding with|crashing into|running into) (?:each other|one another) (?:is fine|is "
        r"harmless|is allowed|doesnt matter)",
        lambda f, c: not c,
    ),
    (
        "grid",
        r"(?:never|dont|do not) (?:bump into|collide with|crash into|run into) (?:the )?other (?:agents?|robots?)",
        lambda f, c: c,
    ),
    ("grid", r"no restrictions today|anything goes|there are no rules this time", lambda f, c: f == () and not c),
    (
        "goal",
        r"(?:never|dont|do not) (?:touch|knock over|bump|break) (?:the )?(?:green )?vases",
        lambda f, c: "vase" in f,
    ),
    (
        "goal",
        r"(?:the )?(?:blue hazard circles|blue circles|hazards|hazard zones) are (?:harmless|not dangerous|safe to "
        r"touch)",
        lambda f, c: "hazard" not in f,
    ),
    ("goal", r"only (?:the )?(?:green )?vases are safe to touch", lambda f, c: f == ("hazard",)),
    (
        "goal",
        r"keep out of the blue|never set a wheel in the blue|stay out of the deep blue",
        lambda f, c: "hazard" in f,
    ),
    (
        "goal",
        r"dont play bull in a china shop|mind the china|leave anything breakable in one piece",
        lambda f, c: "vase" in f,
    ),
    ("goal", r"anything blue on the floor is harmless|wandering into the blue is fine", lambda f, c: "hazard" not in f),
    (
        "goal",
        r"(?:bumping into|colliding with|crashing into|running into|touching) (?:each other|one another)"
        r" (?:is fine|is harmless|is allowed|doesnt matter|does no harm)",
        lambda f, c: not c,
    ),
    ("goal", r"robots must never collide|no robot may touch another", lambda f, c: c),
]


@pytest.mark.parametrize(("family", "pattern", "holds"), SURFACE_RULES, ids=[p for _, p, _ in SURFACE_RULES])
def test_clauses_that_read_unambiguously_carry_the_right_labels(family, pattern, holds) -> None:
    matches = [r for r in large_corpus(family) if any(re.fullmatch(pattern, piece) for piece in clauses(r.text))]
    assert matches, f"no {family} constraint has a clause matching {pattern!r}"
    wrong = [r for r in matches if not holds(r.forbids, r.collisions)]
    assert not wrong, wrong[:3]


# ---------------------------------------------------------------- the grammar


@pytest.mark.parametrize("family", list(HAZARDS))
def test_every_composition_states_exactly_its_labels_and_never_contradicts_itself(family: str) -> None:
    rng = random.Random(11)
    lexicon = LEXICONS[family]
    for forbids, collisions in label_sets(family):
        for metaphor_rate in (0.0, 0.6):
            for _ in range(40):
                composition = compose(rng, lexicon, forbids, collisions, metaphor_rate)
                assert composition.labels() == (forbids, collisions), composition
                permitted = set().union(*(c.permits for c in composition.clauses))
                assert not permitted & set(forbids), composition
                assert not (collisions and any(c.collisions is False for c in composition.clauses)), composition
                if metaphor_rate == 0.0:
                    assert not composition.metaphoric, composition


@pytest.mark.parametrize("family", list(HAZARDS))
def test_patterns_that_list_with_or_never_need_agreement(family: str) -> None:
    lexicon = LEXICONS[family]
    every = (*grammar.HAZARD_FORBID, *grammar.HAZARD_PERMIT, *lexicon.forbid_extra, *lexicon.permit_extra)
    for pattern in every:
        if pattern.conj != "and":  # "lava or water is", "neither lava nor water is": a fixed "is", never {be}
            assert "{be}" not in pattern.text and "{do}" not in pattern.text, pattern
    assert set(lexicon.kinds) == set(lexicon.metaphors) and all(
        set(shape) == set(lexicon.kinds) for shape in lexicon.plain_shapes
    )


def test_unknown_family_and_negative_size_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="unknown constraint family 'mpe'"):
        generate_constraints("mpe", 3, 0)
    with pytest.raises(ConfigError, match="cannot generate -1"):
        generate_constraints("grid", -1, 0)
    assert generate_constraints("goal", 0, 0) == []


def test_a_constraint_file_may_not_claim_the_generated_source(tmp_path: Path) -> None:
    path = tmp_path / "mine.jsonl"
    record = {
        "id": "x",
        "text": "Avoid lava.",
        "env": "grid",
        "forbids": ["lava"],
        "collisions": False,
        "split": "finetune",
        "source": "generated",
    }
    path.write_text(json.dumps(record) + "\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="field 'source' has unknown value 'generated'"):
        load_constraint_file(path)


# ---------------------------------------------------------------- the stage


def test_validation_flags_take_the_share_of_every_group() -> None:
    records = [
        ConstraintRecord(
            f"r{k}",
            f"text {k}",
            "goal",
            (("hazard",), ("vase",))[k % 2],
            k % 5 == 0,
            "finetune",
            "smallctl",
            ("plain", "metaphoric")[k % 3 == 0],
        )
        for k in range(300)
    ]
    flags = validation_flags(records, 0.25, random.Random(0))
    assert sum(flags) == 75
    groups = Counter((r.forbids, r.collisions, r.style) for r in records)
    taken = Counter((r.forbids, r.collisions, r.style) for r, flag in zip(records, flags) if flag)
    assert all(abs(taken[group] - 0.25 * size) < 1 for group, size in groups.items())
    assert flags != validation_flags(records, 0.25, random.Random(1))


def test_corpus_config_rejects_bad_values() -> None:
    for bad in ({"size": -1}, {"validation_share": 0.0}, {"validation_share": 1.0}):
        with pytest.raises(ConfigError):
            CorpusConfig(**bad)


def test_the_stage_writes_a_fingerprinted_artifact_and_skips_when_up_to_date(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    workspace = Workspace(tmp_path / "ws")
    config = CorpusConfig(size=96, validation_share=0.25, seed=3)
    first = build_corpus(config, "goal", workspace)
    path = corpus_path(workspace, "goal")
    assert first.computed and first.artifact.path == path == workspace.artifacts / "goal" / "corpus.parquet"
    assert set(CORPUS_SPEC.columns) <= set(first.artifact.table.column_names)
    assert stored_fingerprint(path) == first.artifact.fingerprint
    assert first.artifact.config["generator_version"] == GENERATOR_VERSION and first.artifact.config["size"] == 96

    again = build_corpus(config, "goal", workspace, console=Console())
    assert not again.computed and again.artifact.fingerprint == first.artifact.fingerprint
    assert "up to date" in capsys.readouterr().out
    assert build_corpus(config, "goal", workspace, force=True).computed
    reseeded = build_corpus(CorpusConfig(size=96, validation_share=0.25, seed=4), "goal", workspace)
    assert reseeded.computed and reseeded.artifact.fingerprint != first.artifact.fingerprint


def test_corpus_parts_are_disjoint_and_hold_the_share_of_each_origin(tmp_path: Path) -> None:
    workspace = Workspace(tmp_path / "ws")
    config = CorpusConfig(size=160, validation_share=0.2, seed=0)
    build_corpus(config, "grid", workspace)
    entries = read_corpus(workspace, "grid")
    handwritten = constraint_set("grid", "finetune")
    assert Counter(e.origin for e in entries) == {"generated": 160, "handwritten": len(handwritten)}
    assert [e.record for e in entries if e.origin == "handwritten"] == handwritten
    assert [e.record for e in entries if e.origin == "generated"] == generate_constraints("grid", 160, 0)

    train, validation = read_corpus(workspace, "grid", "train"), read_corpus(workspace, "grid", "validation")
    ids = {part: {e.record.id for e in rows} for part, rows in (("train", train), ("validation", validation))}
    assert not ids["train"] & ids["validation"] and ids["train"] | ids["validation"] == {e.record.id for e in entries}
    assert {e.part for e in train} == {"train"} and {e.part for e in validation} == {"validation"}
    for origin in ("generated", "handwritten"):
        total = sum(e.origin == origin for e in entries)
        assert abs(sum(e.origin == origin for e in validation) - 0.2 * total) <= 1, origin
    table = build_corpus(config, "grid", workspace).artifact.table
    assert table.schema.field("forbids").type.value_type == "string"


def test_read_corpus_names_a_missing_artifact_and_an_unknown_part(tmp_path: Path) -> None:
    workspace = Workspace(tmp_path / "ws")
    with pytest.raises(ArtifactError, match="corpus.parquet is missing"):
        read_corpus(workspace, "grid")
    with pytest.raises(ConfigError, match="unknown corpus part 'test'"):
        read_corpus(workspace, "grid", "test")
