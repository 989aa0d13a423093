"""Named constraint sets: a user's constraint files, kept in the workspace under a name, with tables of their own.

``smallctl precompute --env grid-onepath --constraints my.jsonl [--name NAME]`` stores the
file's records (validated) as ``<workspace>/constraint-sets/<NAME>.jsonl``, NAME being the
file's stem unless ``--name`` gives one, and builds that set's artifacts beside the shipped
set's, never over them:

- its condensed forms in ``artifacts/<family>/condensed@NAME.parquet``;
- its embeddings and cost tables in ``artifacts/<env>/<variant>@NAME/`` (beside
  ``artifacts/<env>/<variant>/``).

The family's models (corpus, encoder, labeler, verifiers) are shared by every set and trained
on the finetune corpus alone, so scoring a set never retrains them. A set is selected by the
suffix ``@NAME`` of a cost-table variant (``full@NAME``, ``no-verify@NAME``; see
:func:`~smallctl.language.config.variant_name`): ``smallctl train --constraint-set
NAME`` (or ``--cost-variant full@NAME``), ``smallctl eval RUN --constraint-set NAME`` and
``smallctl sweep … --constraint-set NAME``. Storing a set again under the same name replaces
it; the stages then rebuild its tables, as for any changed input.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path

from smallctl.core.atomic import atomic_path
from smallctl.core.constraint_sets import load_constraint_files
from smallctl.core.errors import ConfigError
from smallctl.core.workspace import Workspace
from smallctl.language.config import LanguageConfig, check_set_name

SETS_FOLDER = "constraint-sets"
"""The workspace folder of the stored sets."""


def set_path(workspace: Workspace, name: str) -> Path:
    """``<workspace>/constraint-sets/<name>.jsonl``."""
    return workspace.root / SETS_FOLDER / f"{check_set_name(name)}.jsonl"


def stored_sets(workspace: Workspace) -> list[str]:
    """The names of the sets stored in ``workspace``, sorted."""
    folder = workspace.root / SETS_FOLDER
    return sorted(p.stem for p in folder.glob("*.jsonl")) if folder.is_dir() else []


def store_set(workspace: Workspace, name: str, paths: Sequence[Path]) -> tuple[Path, bool]:
    """Store the records of ``paths`` (validated: a bad file is a ConfigError naming its line)
    as set ``name``; return its path and whether it was written (False when it already held
    exactly these records)."""
    records = load_constraint_files(paths)
    lines = [json.dumps({**asdict(r), "forbids": list(r.forbids)}, ensure_ascii=False, sort_keys=True) for r in records]
    text = "\n".join(lines) + "\n"
    path = set_path(workspace, name)
    if path.is_file() and path.read_text(encoding="utf-8") == text:
        return path, False
    with atomic_path(path) as temporary:
        temporary.write_text(text, encoding="utf-8")
    return path, True


def stored_set(workspace: Workspace, name: str) -> Path:
    """The stored file of set ``name``; a ConfigError naming the command that stores it if there is none."""
    path = set_path(workspace, name)
    if not path.is_file():
        known = stored_sets(workspace)
        have = f"this workspace has {', '.join(known)}" if known else "this workspace has none yet"
        raise ConfigError(
            f"no constraint set {name!r} in {workspace.root} ({have})",
            f"score your file first: smallctl precompute --env ENV --constraints FILE --name {name}",
        )
    return path


def resolve_set(config: LanguageConfig, workspace: Workspace) -> tuple[LanguageConfig, bool]:
    """``config`` with its constraint set's stored file as its constraints; and whether the set was (re)stored.

    A config with ``constraints`` (a user's files) stores them under its set name first; one
    with only a set name reads that set's stored file (ConfigError if none); the shipped set's
    config is returned as it is.
    """
    if config.constraint_set is None:
        return config, False
    if config.constraints is not None:
        stored = set_path(workspace, config.constraint_set)
        if tuple(config.constraints) == (stored,):
            return config, False
        path, written = store_set(workspace, config.constraint_set, config.constraints)
        return replace(config, constraints=(path,)), written
    return replace(config, constraints=(stored_set(workspace, config.constraint_set),)), False
