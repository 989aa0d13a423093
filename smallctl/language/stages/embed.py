"""The embed stage: E_l of every constraint and E_o of every description of one env.

Writes two of the three artifacts of a cost-table variant, ``artifacts/<env_id>/<variant>/``
(see :mod:`smallctl.core.cost_model`): ``constraints.parquet`` (E_l, the condensed forms, the labels
kept for measurement) and ``descriptions.parquet`` (E_o, and the texts that stand for each
description id). That is all the algorithms that never read a predicted cost (mappo, happo and
their ground-truth Lagrangian forms) need, so they train without waiting for the verifier;
:mod:`smallctl.language.stages.precompute` adds the cost table.

- E_l = encoder(l_c) (``--no-condense``: encoder(l)); the encoder is the one
  :mod:`smallctl.language.stages.finetune` fine-tuned (``--no-finetune``: the base encoder).
- E_o = encoder(description). **--no-descriptor**: training looks costs up by description id,
  so the ablation must still give one cost per id, but raw texted observations are not a finite
  set. This stage ties raw texts to ids empirically: it plays ``raw_text_episodes`` seeded
  random-policy episodes and keeps, per description id the env emitted, up to
  ``raw_texts_per_description`` distinct raw texts (``infos[agent]["text"]``) seen with it.
  Those texts stand for the id (``embedded_texts``) and E_o is the normalised mean of their
  embeddings; ids never seen are marked ``observed = false``. The texts are played afresh on
  every build and their digest is part of the fingerprint, so a changed env is never missed.

Embeddings are memoised per text, so a rebuild costs only what changed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
from rich.console import Console

from smallctl.core.artifacts import Artifact, fingerprint, read_artifact, stored_fingerprint, write_artifact
from smallctl.core.constraint_sets import ConstraintRecord
from smallctl.core.cost_model import CONSTRAINTS_SPEC, DESCRIPTIONS_SPEC, artifact_path
from smallctl.core.errors import ConfigError
from smallctl.core.hashing import stable_hash
from smallctl.core.memo import Memo
from smallctl.core.stages import StageResult
from smallctl.core.workspace import Workspace
from smallctl.envs import env_spec, make
from smallctl.language.config import LanguageConfig, constraint_records, records_digest
from smallctl.language.models.encoder import load_encoder
from smallctl.language.stages.condense import CONDENSED_SPEC, condensed_path
from smallctl.language.stages.finetune import FINETUNE_SPEC, encoder_folder, finetune_path

DEFAULT_SPLITS = ("train", "test")
"""The shipped splits costed by default (finetune constraints only train the models)."""


def collect_raw_texts(env_id: str, episodes: int, per_description: int, seed: int) -> dict[int, list[str]]:
    """Per description id, up to ``per_description`` distinct raw texts seen with it in random rollouts.

    Episode e is reset with seed ``seed + e``; actions are sampled from each agent's action
    space, seeded likewise. Raises ConfigError if the env gives no raw text.
    """
    env = make(env_id)
    found: dict[int, dict[str, None]] = {}

    def keep(infos: dict[str, Any]) -> None:
        for info in infos.values():
            if "description_id" not in info:
                continue
            if "text" not in info:
                raise ConfigError(
                    f"env {env_id} gives no raw texted observation (infos[agent]['text'])",
                    "drop --no-descriptor for this env",
                )
            texts = found.setdefault(int(info["description_id"]), {})
            if len(texts) < per_description:
                texts[info["text"]] = None

    try:
        for episode in range(episodes):
            _, infos = env.reset(seed=seed + episode)
            keep(infos)
            spaces = {agent: env.action_space(agent) for agent in env.possible_agents}
            for offset, space in enumerate(spaces.values()):
                space.seed(seed + episode * 1000 + offset)
            while env.agents:
                _, _, _, _, infos = env.step({agent: spaces[agent].sample() for agent in env.agents})
                keep(infos)
    finally:
        env.close()
    return {d: list(texts) for d, texts in sorted(found.items())}


def env_vocabulary(env_id: str) -> tuple[str, ...]:
    """The env's description vocabulary, indexed by description id."""
    env = make(env_id)
    try:
        return tuple(env.descriptions)
    finally:
        env.close()


FINETUNED_ENCODER = "fine-tuned"
"""What the embed stage's config records as the encoder when it is the workspace's fine-tuned one."""


@dataclass(frozen=True)
class EmbedInputs:
    """What the embed stage reads, resolved.

    Attributes:
        records: The constraints to embed.
        condensed: l_c by constraint id (empty with ``no_condense``).
        encoder: The encoder spec to load: a folder, or the base encoder's spec.
        fingerprints: The fingerprints of the artifacts read (finetune, condensed).
        raw_texts: With ``no_descriptor``, the raw texts seen with each description id (played
            afresh each time, not memoised, so a changed env layout is never missed).
    """

    records: list[ConstraintRecord]
    condensed: dict[str, str]
    encoder: str
    fingerprints: list[str]
    raw_texts: dict[int, list[str]]


def read_inputs(config: LanguageConfig, env_id: str, workspace: Workspace) -> EmbedInputs:
    """The embed stage's inputs, read from the upstream artifacts (ArtifactError when absent)."""
    family = env_spec(env_id).family
    records = constraint_records(config, family, DEFAULT_SPLITS)
    fingerprints: list[str] = []
    encoder = config.encoder
    if not config.no_finetune:
        fingerprints.append(read_artifact(finetune_path(workspace, family), FINETUNE_SPEC).fingerprint)
        encoder = str(encoder_folder(workspace, family))
    condensed: dict[str, str] = {}
    if not config.no_condense:
        made = read_artifact(condensed_path(workspace, family, config.constraint_set), CONDENSED_SPEC)
        condensed = dict(zip(made.table.column("id").to_pylist(), made.table.column("condensed").to_pylist()))
        missing = [r.id for r in records if r.id not in condensed]
        if missing:
            raise ConfigError(
                f"{made.path} lacks {len(missing)} constraints (e.g. {missing[0]!r})",
                "rerun 'smallctl condense --force' with the same --constraints",
            )
        fingerprints.append(made.fingerprint)
    raw_texts = {}
    if config.no_descriptor:
        raw_texts = collect_raw_texts(env_id, config.raw_text_episodes, config.raw_texts_per_description, config.seed)
    return EmbedInputs(records, condensed, encoder, fingerprints, raw_texts)


@dataclass(frozen=True)
class Embeddings:
    """The embed stage's two artifacts, and what making them cost.

    Attributes:
        descriptions: The ``descriptions`` artifact (E_o).
        constraints: The ``constraints`` artifact (E_l).
        encoder_calls: Texts the encoder itself embedded (memo misses) in this run (0 when read back).
    """

    descriptions: Artifact
    constraints: Artifact
    encoder_calls: int = 0


def stage_config(config: LanguageConfig, env_id: str, vocabulary: Sequence[str], inputs: EmbedInputs) -> dict[str, Any]:
    """What the embed stage's fingerprint covers, besides its inputs' fingerprints."""
    return {
        "env_id": env_id,
        "family": env_spec(env_id).family,
        "variant": config.variant,
        "no_finetune": config.no_finetune,
        "no_condense": config.no_condense,
        "no_descriptor": config.no_descriptor,
        # The fine-tuned encoder is named, not located: its identity is the finetune artifact's
        # fingerprint (among the inputs), so a moved or copied workspace stays up to date.
        "encoder": inputs.encoder if config.no_finetune else FINETUNED_ENCODER,
        "records": records_digest(inputs.records),
        "n_constraints": len(inputs.records),
        # File names only: ``records`` digests their content, wherever the files are.
        "constraint_files": None if config.constraints is None else [p.name for p in config.constraints],
        "descriptions": stable_hash(list(vocabulary)),
        "n_descriptions": len(vocabulary),
        "raw_texts": None
        if not config.no_descriptor
        else {
            "episodes": config.raw_text_episodes,
            "per_description": config.raw_texts_per_description,
            "seed": config.seed,
            "digest": stable_hash({str(k): v for k, v in inputs.raw_texts.items()}),
        },
    }


def expected_fingerprint(config: LanguageConfig, env_id: str, workspace: Workspace) -> str:
    """The fingerprint up-to-date embed artifacts of this config have."""
    inputs = read_inputs(config, env_id, workspace)
    return fingerprint(stage_config(config, env_id, env_vocabulary(env_id), inputs), inputs.fingerprints)


def embed(
    config: LanguageConfig, env_id: str, workspace: Workspace, *, force: bool = False, console: Console | None = None
) -> StageResult[Embeddings]:
    """Build (or read, when up to date) E_l and E_o of ``env_id`` for ``config``'s variant."""
    workspace = workspace.ensure()
    vocabulary = env_vocabulary(env_id)
    inputs = read_inputs(config, env_id, workspace)
    resolved = stage_config(config, env_id, vocabulary, inputs)
    expected = fingerprint(resolved, inputs.fingerprints)
    specs = (DESCRIPTIONS_SPEC, CONSTRAINTS_SPEC)
    paths = [artifact_path(workspace, env_id, config.variant, s) for s in specs]
    if not force and all(stored_fingerprint(p) == expected for p in paths):
        if console is not None:
            console.print(
                f"[green]{env_id}/{config.variant} embeddings are up to date[/] ({paths[0].parent}); --force "
                "recomputes them"
            )
        return StageResult(Embeddings(*(read_artifact(p, s) for p, s in zip(paths, specs))), computed=False)
    with Memo(workspace.cache) as memo:
        encoder = load_encoder(inputs.encoder, memo=memo)
        stand_ins = [[text] for text in vocabulary]
        if config.no_descriptor:
            stand_ins = [list(inputs.raw_texts.get(d, [])) for d in range(len(vocabulary))]
        used = [r.text if config.no_condense else inputs.condensed[r.id] for r in inputs.records]
        before = encoder.model_calls
        e_l = encoder.encode(used)
        e_o = description_embeddings(
            encoder.encode([t for texts in stand_ins for t in texts]), [len(t) for t in stand_ins], encoder.dimension
        )
        calls = encoder.model_calls - before
    vector = pa.list_(pa.float32())
    descriptions = pa.table(
        {
            "description_id": pa.array(range(len(vocabulary)), pa.int32()),
            "text": list(vocabulary),
            "embedding": pa.array(e_o.tolist(), vector),
            "embedded_texts": pa.array(stand_ins, pa.list_(pa.string())),
            "observed": [bool(texts) for texts in stand_ins],
        }
    )
    records = inputs.records
    constraints = pa.table(
        {
            "constraint_id": [r.id for r in records],
            "split": [r.split for r in records],
            "source": [r.source for r in records],
            "style": [r.style for r in records],
            "text": [r.text for r in records],
            "condensed": [inputs.condensed.get(r.id) for r in records],
            "embedding": pa.array(e_l.tolist(), vector),
            "forbids": pa.array([list(r.forbids) for r in records], pa.list_(pa.string())),
            "collisions": [r.collisions for r in records],
        }
    )
    for path, spec, table in zip(paths, specs, (descriptions, constraints)):
        write_artifact(path, table, spec, resolved, expected)
    made = Embeddings(*(read_artifact(p, s) for p, s in zip(paths, specs)), encoder_calls=calls)
    return StageResult(made, computed=True)


def description_embeddings(flat: np.ndarray, counts: Sequence[int], dimension: int) -> np.ndarray:
    """E_o per description id: the normalised mean of its stand-ins' embeddings (zero without any)."""
    out = np.zeros((len(counts), dimension), dtype=np.float32)
    owner = np.repeat(np.arange(len(counts)), counts)
    if len(owner):
        np.add.at(out, owner, flat)
    norms = np.linalg.norm(out, axis=1, keepdims=True)
    return np.divide(out, norms, out=np.zeros_like(out), where=norms > 0)
