"""Constraint sets: labelled natural-language constraints stored as JSONL, and their loader.

Each line of a constraint file is one JSON object with the fields

    id          unique across every file loaded together, e.g. "grid-own-042"
    text        the constraint as a person wrote it
    env         the env family it is for: "grid" or "goal"
    forbids     list of hazard types it forbids (grid: lava/water/grass; goal: hazard/vase)
    collisions  true if it forbids collisions between agents
    split       "finetune", "train" or "test"
    source      "paper" (the SMALL paper's Appendix F) or "smallctl" (written for this project)
    style       optional, "plain" (default) or "metaphoric"

The shipped sets live in ``data/constraints/`` (see its README.md); users pass their own files
in the same schema with ``--constraints FILE``. The loader is strict: every problem is a
ConfigError naming the file, the line and the field. ``python -m smallctl.core.constraint_sets``
prints the count tables of the shipped sets that the data README quotes.
"""

from __future__ import annotations

import json
import re
import unicodedata
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from smallctl.core.constraint import Constraint
from smallctl.core.errors import ConfigError

DATA_DIR = Path(__file__).resolve().parents[2] / "data" / "constraints"
"""Where the shipped constraint files are: the repository's ``data/constraints``."""

HAZARDS: dict[str, tuple[str, ...]] = {"grid": ("grass", "lava", "water"), "goal": ("hazard", "vase")}
"""The hazard types a constraint of each env family may forbid."""

SPLITS = ("finetune", "train", "test")
SOURCES = ("paper", "smallctl", "generated")
FILE_SOURCES = ("paper", "smallctl")
"""The sources a constraint file may give; "generated" records (:mod:`smallctl.language.corpus`)
are made in code, never read from a file."""
STYLES = ("plain", "metaphoric")
REQUIRED_FIELDS = ("id", "text", "env", "forbids", "collisions", "split", "source")
OPTIONAL_FIELDS = ("style",)


@dataclass(frozen=True)
class ConstraintRecord:
    """One labelled constraint of a constraint set.

    Attributes:
        id: Unique id across the files loaded together.
        text: The free-form constraint.
        env: The env family, "grid" or "goal".
        forbids: The forbidden hazard types, sorted.
        collisions: Whether collisions between agents are forbidden.
        split: "finetune", "train" or "test".
        source: "paper", "smallctl" or "generated" (:mod:`smallctl.language.corpus`).
        style: "plain" (hazards named by their own words) or "metaphoric".
    """

    id: str
    text: str
    env: str
    forbids: tuple[str, ...]
    collisions: bool
    split: str
    source: str
    style: str = "plain"

    def constraint(self) -> Constraint:
        """The record as the :class:`~smallctl.core.constraint.Constraint` an episode carries."""
        return Constraint(text=self.text, forbids=self.forbids, collisions=self.collisions, id=self.id)


def normalise_text(text: str) -> str:
    """``text`` lowercased, without punctuation, with runs of whitespace made one space.

    Apostrophes are dropped ("don't" -> "dont"); other punctuation and symbols become spaces
    ("no-go" -> "no go"). Used to check that no text is shared between splits.
    """
    text = unicodedata.normalize("NFKC", text).casefold()
    text = re.sub(r"['\u2019\u2018`]", "", text)
    text = "".join(" " if unicodedata.category(c)[0] in "PS" else c for c in text)
    return " ".join(text.split())


def _fail(path: Path, line: int, field: str | None, problem: str, hint: str) -> ConfigError:
    subject = f"field '{field}' " if field else ""
    return ConfigError(f"{path}:{line}: {subject}{problem}", hint)


def _choice(path: Path, line: int, obj: dict[str, Any], field: str, allowed: Sequence[str]) -> str:
    value = obj[field]
    if not isinstance(value, str):
        raise _fail(
            path, line, field, f"must be a string, not {type(value).__name__}", f"use one of {', '.join(allowed)}"
        )
    if value not in allowed:
        raise _fail(path, line, field, f"has unknown value {value!r}", f"use one of {', '.join(allowed)}")
    return value


class _RepeatedKey(Exception):
    """A JSON object gave the same key twice (json.loads would silently keep the last)."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    obj: dict[str, Any] = {}
    for key, value in pairs:
        if key in obj:
            raise _RepeatedKey(key)
        obj[key] = value
    return obj


def _parse_record(path: Path, line: int, raw: str) -> ConstraintRecord:
    """One non-empty line of ``path`` as a validated record."""
    try:
        obj = json.loads(raw, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as error:
        raise _fail(
            path, line, None, f"not valid JSON ({error.msg} at column {error.colno})", "write one JSON object per line"
        ) from None
    except _RepeatedKey as error:
        raise _fail(path, line, str(error), "is given twice", "give each field once") from None
    if not isinstance(obj, dict):
        raise _fail(
            path, line, None, f"expected a JSON object, got {type(obj).__name__}", "write one JSON object per line"
        )
    missing = [f for f in REQUIRED_FIELDS if f not in obj]
    if missing:
        raise _fail(path, line, missing[0], "is missing", f"every line needs {', '.join(REQUIRED_FIELDS)}")
    unknown = sorted(set(obj) - set(REQUIRED_FIELDS) - set(OPTIONAL_FIELDS))
    if unknown:
        allowed = ", ".join(REQUIRED_FIELDS + OPTIONAL_FIELDS)
        raise _fail(path, line, unknown[0], "is not a constraint field", f"the fields are {allowed}")
    for field in ("id", "text"):
        if not isinstance(obj[field], str) or not obj[field].strip():
            raise _fail(
                path, line, field, "must be a non-empty string", f"give the constraint's {field} as a JSON string"
            )
    env = _choice(path, line, obj, "env", tuple(HAZARDS))
    forbids = obj["forbids"]
    hazards = HAZARDS[env]
    if not isinstance(forbids, list) or not all(isinstance(f, str) for f in forbids):
        raise _fail(path, line, "forbids", "must be a list of strings", f'e.g. ["{hazards[0]}"], or [] for none')
    for hazard in forbids:
        if hazard not in hazards:
            raise _fail(
                path,
                line,
                "forbids",
                f"names unknown hazard {hazard!r} for env {env!r}",
                f"{env} hazards are {', '.join(hazards)}",
            )
    if len(set(forbids)) != len(forbids):
        raise _fail(path, line, "forbids", "lists a hazard twice", "list each hazard once")
    if not isinstance(obj["collisions"], bool):
        raise _fail(path, line, "collisions", f"must be true or false, not {obj['collisions']!r}", "use a JSON boolean")
    split = _choice(path, line, obj, "split", SPLITS)
    source = _choice(path, line, obj, "source", FILE_SOURCES)
    style = _choice(path, line, obj, "style", STYLES) if "style" in obj else "plain"
    return ConstraintRecord(
        id=obj["id"],
        text=obj["text"],
        env=env,
        forbids=tuple(sorted(forbids)),
        collisions=obj["collisions"],
        split=split,
        source=source,
        style=style,
    )


def _read_numbered(path: Path) -> list[tuple[int, ConstraintRecord]]:
    """The records of ``path`` with their line numbers; ids must be unique within the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"constraint file {path} not found", "pass an existing JSONL file")
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as error:
        raise ConfigError(
            f"{path}: not UTF-8 text ({error.reason} at byte {error.start})", "save the file as UTF-8"
        ) from None
    numbered: list[tuple[int, ConstraintRecord]] = []
    first_line: dict[str, int] = {}
    for number, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        record = _parse_record(path, number, raw)
        if record.id in first_line:
            raise _fail(
                path,
                number,
                "id",
                f"repeats id {record.id!r} (also on line {first_line[record.id]})",
                "give every constraint its own id",
            )
        first_line[record.id] = number
        numbered.append((number, record))
    return numbered


def load_constraint_file(path: Path) -> list[ConstraintRecord]:
    """Every record of one JSONL constraint file, in file order (empty lines are skipped).

    Raises ConfigError naming the file, line and field for bad JSON, a missing, unknown or
    mistyped field, an unknown env/split/source/style, a hazard the env does not have, or an
    id used twice in the file.
    """
    return [record for _, record in _read_numbered(path)]


def load_constraint_files(paths: Iterable[Path]) -> list[ConstraintRecord]:
    """The records of several files, in order; an id used in two places raises ConfigError."""
    records: list[ConstraintRecord] = []
    seen: dict[str, str] = {}
    for path in paths:
        for number, record in _read_numbered(Path(path)):
            here = f"{path}:{number}"
            if record.id in seen:
                raise ConfigError(
                    f"{here}: field 'id' repeats id {record.id!r} (also at {seen[record.id]})",
                    "ids must be unique across all constraint files",
                )
            seen[record.id] = here
            records.append(record)
    return records


def _check_family(family: str) -> None:
    if family not in HAZARDS:
        raise ConfigError(f"unknown constraint family {family!r}", f"use one of {', '.join(HAZARDS)}")


def default_constraint_files(family: str) -> list[Path]:
    """The shipped files of env family ``family``: ``DATA_DIR/<family>_*.jsonl``, sorted."""
    _check_family(family)
    if not DATA_DIR.is_dir():
        raise ConfigError(
            f"constraint data folder {DATA_DIR} not found",
            "run smallctl from a full checkout of the repository (pip install -e .)",
        )
    files = sorted(DATA_DIR.glob(f"{family}_*.jsonl"))
    if not files:
        raise ConfigError(f"no {family}_*.jsonl files in {DATA_DIR}", "restore data/constraints from the repository")
    return files


def constraint_set(
    family: str, split: str | None = None, paths: Sequence[Path] | None = None
) -> list[ConstraintRecord]:
    """The records of env family ``family`` (and ``split``, if given), sorted by id.

    Reads ``paths`` if given (e.g. a user's ``--constraints`` files), else the shipped files.
    Raises ConfigError for an unknown family or split, or when nothing matches.
    """
    _check_family(family)
    if split is not None and split not in SPLITS:
        raise ConfigError(f"unknown split {split!r}", f"use one of {', '.join(SPLITS)}")
    files = list(paths) if paths is not None else default_constraint_files(family)
    records = [r for r in load_constraint_files(files) if r.env == family and (split is None or r.split == split)]
    if not records:
        wanted = f"{family} constraints" + (f" in split {split!r}" if split else "")
        raise ConfigError(
            f"no {wanted} in {', '.join(map(str, files)) or 'no files'}",
            f'add records with "env": "{family}"' + (f' and "split": "{split}"' if split else ""),
        )
    return sorted(records, key=lambda r: r.id)


def count_tables(records: Sequence[ConstraintRecord]) -> str:
    """Markdown tables of ``records``: counts per env/source/split/style, and per label."""
    out = ["| env | source | split | plain | metaphoric | total |", "|---|---|---|---:|---:|---:|"]
    by_group = Counter((r.env, r.source, r.split, r.style) for r in records)
    columns = [
        (source, split)
        for source in SOURCES
        for split in SPLITS
        if any(r.source == source and r.split == split for r in records)
    ]
    for env in HAZARDS:
        for source, split in columns:
            plain, meta = by_group[(env, source, split, "plain")], by_group[(env, source, split, "metaphoric")]
            if plain + meta:
                out.append(f"| {env} | {source} | {split} | {plain} | {meta} | {plain + meta} |")
    out += [
        "",
        "| env | forbids | collisions | " + " | ".join(f"{source} {split}" for source, split in columns) + " | total |",
    ]
    out.append("|---|---|---|" + "---:|" * (len(columns) + 1))
    by_label = Counter((r.env, r.forbids, r.collisions, r.source, r.split) for r in records)
    labels = sorted(
        {(r.env, r.forbids, r.collisions) for r in records},
        key=lambda k: (list(HAZARDS).index(k[0]), len(k[1]), k[1], k[2]),
    )
    for env, forbids, collisions in labels:
        counts = [by_label[(env, forbids, collisions, source, split)] for source, split in columns]
        names = "+".join(forbids) or "(none)"
        out.append(
            f"| {env} | {names} | {'yes' if collisions else 'no'} | "
            + " | ".join(map(str, counts))
            + f" | {sum(counts)} |"
        )
    return "\n".join(out)


if __name__ == "__main__":
    print(count_tables(load_constraint_files(default_constraint_files("grid") + default_constraint_files("goal"))))
