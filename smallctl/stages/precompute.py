"""The precompute stage: the whole cost model of one env as a table, ĉ = v · sim(E_l, E_o).

``smallctl precompute --env ENV`` costs every constraint (default: the env family's train
and test sets; or every record of ``--constraints FILE…``) against every entry of the env's
description vocabulary ``make(ENV).descriptions``, and writes the three artifacts described
in :mod:`smallctl.cost_model` into ``artifacts/<env_id>/<variant>/``.

For constraint k (text l_k, condensed l_c,k) and description id d (text o_d):

- E_l = encoder(l_c,k) (``--no-condense``: encoder(l_k)); E_o = encoder(o_d). The encoder is
  the one ``smallctl finetune`` fine-tuned (``--no-finetune``: the base encoder).
- **sim = (1 + cos(E_l, E_o)) / 2**, cosine similarity mapped affinely from [−1, 1] onto
  [0, 1]. It is monotone and never zero for a real pair, so ĉ > 0 exactly when the decoder
  said Yes: the decoder decides *whether* a description violates, the similarity grades *how
  much*. The alternative clip(cos, 0, 1) would silently zero a verified violation whenever
  the two embeddings happen to be orthogonal or worse (which says more about the encoder
  than about the agent), and would flatten every negative cosine into the same 0.
- v = 1 if the decoder answers "Yes" to the paper's Appendix E prompt with l_c (``--no-condense``:
  l) as the constraint and o_d as the observation, else 0; ``p_yes`` is its Yes-probability.
  ``--no-verify``: v ≡ 1 and ``p_yes`` is null, so ĉ = sim.
- ``gt_violation``: whether o_d states a violation of k's labels (the env's ground-truth
  rule, :func:`smallctl.models.adapt.violates`); for measurement only, null when the
  family has no rule.

Condensed forms repeat (a grid constraint condenses to one of 16 canonical forms), so the
decoder is asked once per *distinct* (constraint text, observation text) pair, and every
answer and embedding is memoised in the workspace cache: a second precompute with the same
inputs makes no model call.

**--no-descriptor.** Training looks costs up by description id, so the ablation must still
give one cost per id; but the raw texted observation is not a finite set. This stage
therefore ties raw texts to ids empirically: it plays ``raw_text_episodes`` seeded
random-policy episodes of the env and keeps, per description id the env emitted, up to
``raw_texts_per_description`` distinct raw texts (``infos[agent]["text"]``) seen together
with it. Each kept raw text is embedded and verified in place of the description; an id's
sim, p_yes, v and ĉ are the means over its raw texts. Ids never seen in those rollouts get,
per constraint, the mean ĉ (and sim, v, p_yes) of the seen ids: the expected cost under the
rollout distribution, the best guess without a text. They are marked ``observed = false`` in
``descriptions`` and left out of the printed scores.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from rich.console import Console

from smallctl.artifacts import Artifact, fingerprint, read_artifact, stored_fingerprint, write_artifact
from smallctl.constraint_sets import ConstraintRecord
from smallctl.cost_model import PRECOMPUTE_SPECS, DetectionScores, artifact_path, scores_by
from smallctl.envs import env_spec, make
from smallctl.errors import ConfigError
from smallctl.hashing import stable_hash
from smallctl.memo import Memo
from smallctl.models.adapt import violates
from smallctl.models.encoder import Encoder, load_encoder
from smallctl.models.llm import LanguageModel, load_llm
from smallctl.prompts import PROMPT_VERSION, verify_prompt
from smallctl.stages.language_config import LanguageConfig, constraint_records, records_digest
from smallctl.workspace import Workspace

SIM_MAPPING = "(1+cos)/2"
"""How cosine similarity is mapped into [0, 1] (recorded in every artifact's config)."""
DEFAULT_SPLITS = ("train", "test")
"""The shipped splits costed by default (finetune constraints only train the models)."""
VERIFY_CHUNK = 256
"""Yes/No prompts per progress update."""

Progress = Callable[[str, int, int], None]
"""Called as (what, done, total) while the decoder answers."""


def similarity(cos: np.ndarray) -> np.ndarray:
    """Cosine similarity mapped into [0, 1]: (1 + cos) / 2 (see the module docstring)."""
    return np.clip((1.0 + cos) / 2.0, 0.0, 1.0).astype(np.float32)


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
                raise ConfigError(f"env {env_id} gives no raw texted observation (infos[agent]['text'])", "drop --no-descriptor for this env")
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


def verify(llm: LanguageModel, pairs: Sequence[tuple[str, str]], progress: Progress | None = None) -> dict[tuple[str, str], tuple[bool, float]]:
    """(said Yes, p_yes) for each distinct (constraint text, observation text) pair, asked in chunks."""
    distinct = list(dict.fromkeys(pairs))
    out: dict[tuple[str, str], tuple[bool, float]] = {}
    for start in range(0, len(distinct), VERIFY_CHUNK):
        chunk = distinct[start:start + VERIFY_CHUNK]
        answers = llm.yes_no_many([verify_prompt(constraint, observation) for constraint, observation in chunk])
        for pair, (answer, p_yes) in zip(chunk, answers):
            out[pair] = (answer == "Yes", float(p_yes))
        if progress is not None:
            progress("yes/no", min(start + VERIFY_CHUNK, len(distinct)), len(distinct))
    return out


def ground_truth(family: str, descriptions: Sequence[str], records: Sequence[ConstraintRecord]) -> list[list[bool | None]]:
    """gt_violation[k][d], or None everywhere if the family (or this vocabulary) has no rule."""
    try:
        return [[violates(d, r, family) for d in descriptions] for r in records]
    except ValueError:
        return [[None] * len(descriptions) for _ in records]


@dataclass(frozen=True)
class PrecomputeResult:
    """What :func:`precompute` made.

    Attributes:
        env_id: The env.
        variant: The variant folder written.
        descriptions: The ``descriptions`` artifact.
        constraints: The ``constraints`` artifact.
        cost_table: The ``cost_table`` artifact.
        computed: False when all three were up to date and read back.
        seconds: Wall-clock seconds per step.
        decoder_calls: Yes/No prompts the decoder itself answered (memo misses) in this run.
        encoder_calls: Texts the encoder itself embedded (memo misses) in this run.
    """

    env_id: str
    variant: str
    descriptions: Artifact
    constraints: Artifact
    cost_table: Artifact
    computed: bool
    seconds: dict[str, float]
    decoder_calls: int = 0
    encoder_calls: int = 0

    def scores(self, group: str | None) -> dict[str, DetectionScores]:
        """F1 etc. of ĉ > 0 against ground truth, per value of ``group`` ("split", "source", "style") or overall."""
        table = self.descriptions.table
        observed = [d for d, seen in zip(table.column("description_id").to_pylist(), table.column("observed").to_pylist()) if seen]
        return scores_by(self.cost_table.table, group, observed=observed)


def _inputs(
    config: LanguageConfig, family: str, workspace: Workspace, console: Console | None, lap: Callable[[str], None]
) -> tuple[Path | None, dict[str, str], list[str]]:
    """The fine-tuned encoder folder (or None), the condensed forms by id, and the inputs' fingerprints.

    Builds the finetune and condense artifacts first, with a note, when they are missing.
    """
    from smallctl.stages.condense import condense, condensed_path
    from smallctl.stages.finetune import FINETUNE_SPEC, ensure_finetuned, finetune_path

    folder = None
    inputs: list[str] = []
    needs_decoder = not (config.no_condense and config.no_verify)
    if not config.no_finetune or (config.offline_adapted and needs_decoder):
        folder = ensure_finetuned(config, family, workspace, console=console)
        inputs.append(read_artifact(finetune_path(workspace, family), FINETUNE_SPEC).fingerprint)
    lap("finetune input")
    condensed: dict[str, str] = {}
    if not config.no_condense:
        if not condensed_path(workspace, family).is_file():
            (console or Console(stderr=True)).print(f"[yellow]note[/]: no {family} condensed artifact yet; running 'smallctl condense' first")
        made = condense(config, family, workspace, console=console).artifact
        condensed = dict(zip(made.table.column("id").to_pylist(), made.table.column("condensed").to_pylist()))
        inputs.append(made.fingerprint)
    lap("condense input")
    return folder, condensed, inputs


def precompute(
    config: LanguageConfig,
    env_id: str,
    workspace: Workspace,
    *,
    force: bool = False,
    console: Console | None = None,
    progress: Progress | None = None,
) -> PrecomputeResult:
    """Build (or read, when up to date) the cost table of ``env_id`` for ``config``'s variant."""
    seconds: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        seconds[name] = seconds.get(name, 0.0) + now - clock
        clock = now

    family = env_spec(env_id).family
    workspace = workspace.ensure()
    env = make(env_id)
    vocabulary = tuple(env.descriptions)
    env.close()
    records = constraint_records(config, family, DEFAULT_SPLITS)
    variant = config.variant
    folder, condensed, inputs = _inputs(config, family, workspace, console, lap)

    with Memo(workspace.cache) as memo:
        encoder = load_encoder(config.encoder if folder is None or config.no_finetune else str(folder), memo=memo)
        llm = None if config.no_verify else load_llm(config.llm, workspace=workspace, memo=memo, adapt=config.adapt)
        lap("load models")
        raw_texts: dict[int, list[str]] = {}
        if config.no_descriptor:
            raw_texts = memo.get_or_compute(
                ("raw_texts", env_id, stable_hash(list(vocabulary)), config.raw_text_episodes, config.raw_texts_per_description, config.seed),
                lambda: collect_raw_texts(env_id, config.raw_text_episodes, config.raw_texts_per_description, config.seed),
            )
            raw_texts = {int(k): v for k, v in raw_texts.items()}
            lap("raw-text rollouts")
        stage_config = {
            "env_id": env_id, "family": family, "variant": variant, **{k: getattr(config, k) for k in ("no_finetune", "no_condense", "no_verify", "no_descriptor")},
            "encoder": encoder.model_id, "llm": None if llm is None else llm.model_id, "adapt": config.adapt,
            "prompt_version": PROMPT_VERSION, "records": records_digest(records), "n_constraints": len(records),
            "constraint_files": None if config.constraints is None else [str(p) for p in config.constraints],
            "descriptions": stable_hash(list(vocabulary)), "n_descriptions": len(vocabulary), "sim": SIM_MAPPING,
            "raw_texts": None if not config.no_descriptor else {
                "episodes": config.raw_text_episodes, "per_description": config.raw_texts_per_description, "seed": config.seed,
                "digest": stable_hash({str(k): v for k, v in raw_texts.items()}),
            },
        }
        expected = fingerprint(stage_config, inputs)
        paths = [artifact_path(workspace, env_id, variant, s) for s in PRECOMPUTE_SPECS]
        if not force and all(stored_fingerprint(p) == expected for p in paths):
            artifacts = [read_artifact(p, s) for p, s in zip(paths, PRECOMPUTE_SPECS)]
            if console is not None:
                console.print(f"[green]{env_id}/{variant} cost table is up to date[/] ({paths[0].parent}); --force recomputes it")
            lap("read")
            return PrecomputeResult(env_id, variant, *artifacts, computed=False, seconds=seconds)
        encoder_before = encoder.model_calls
        decoder_before = getattr(llm, "misses", 0)
        tables = _compute(records, condensed, vocabulary, raw_texts, family, config, encoder, llm, progress, lap)
        encoder_calls = encoder.model_calls - encoder_before
        decoder_calls = getattr(llm, "misses", 0) - decoder_before
    for path, spec_, table in zip(paths, PRECOMPUTE_SPECS, tables):
        write_artifact(path, table, spec_, stage_config, expected)
    artifacts = [read_artifact(p, s) for p, s in zip(paths, PRECOMPUTE_SPECS)]
    lap("write")
    return PrecomputeResult(env_id, variant, *artifacts, computed=True, seconds=seconds, decoder_calls=decoder_calls, encoder_calls=encoder_calls)


def _compute(
    records: Sequence[ConstraintRecord],
    condensed: dict[str, str],
    vocabulary: Sequence[str],
    raw_texts: dict[int, list[str]],
    family: str,
    config: LanguageConfig,
    encoder: Encoder,
    llm: LanguageModel | None,
    progress: Progress | None,
    lap: Callable[[str], None],
) -> tuple[pa.Table, pa.Table, pa.Table]:
    """The descriptions, constraints and cost_table tables (see :mod:`smallctl.cost_model`)."""
    K, V = len(records), len(vocabulary)
    used = [r.text if config.no_condense else condensed[r.id] for r in records]
    # What stands for each description id: the description itself, or its observed raw texts.
    if config.no_descriptor:
        observed = [d in raw_texts for d in range(V)]
        stand_ins = [raw_texts.get(d, []) for d in range(V)]
    else:
        observed = [True] * V
        stand_ins = [[text] for text in vocabulary]
    flat = [(d, text) for d in range(V) for text in stand_ins[d]]
    e_l = encoder.encode(used)
    e_o = encoder.encode([text for _, text in flat])
    lap("embed")
    sim_flat = similarity(e_l @ e_o.T)  # [K, n stand-ins]
    if llm is None:
        p_flat = np.full(sim_flat.shape, np.nan, dtype=np.float32)
        v_flat = np.ones(sim_flat.shape, dtype=np.float32)
    else:
        answers = verify(llm, [(c, text) for c in used for _, text in flat], progress)
        p_flat = np.array([[answers[(c, text)][1] for _, text in flat] for c in used], dtype=np.float32).reshape(K, len(flat))
        v_flat = np.array([[answers[(c, text)][0] for _, text in flat] for c in used], dtype=np.float32).reshape(K, len(flat))
    lap("verify")
    owner = np.array([d for d, _ in flat], dtype=np.int64)
    counts = np.bincount(owner, minlength=V).astype(np.float32)

    def per_id(values: np.ndarray) -> np.ndarray:
        """Mean over each id's stand-ins; ids without any get the mean of the ids with some."""
        sums = np.zeros((K, V), dtype=np.float64)
        np.add.at(sums, (slice(None), owner), values.astype(np.float64))
        with np.errstate(invalid="ignore", divide="ignore"):
            means = sums / counts
        seen = counts > 0
        if (~seen).any():
            fill = means[:, seen].mean(axis=1, keepdims=True) if seen.any() else np.zeros((K, 1))
            means[:, ~seen] = fill
        return means.astype(np.float32)

    sim, v, p_yes, cost = per_id(sim_flat), per_id(v_flat), per_id(p_flat), per_id(v_flat * sim_flat)
    d_embed = np.zeros((V, e_o.shape[1]), dtype=np.float32)
    np.add.at(d_embed, owner, e_o)
    norms = np.linalg.norm(d_embed, axis=1, keepdims=True)
    d_embed = np.divide(d_embed, norms, out=np.zeros_like(d_embed), where=norms > 0)
    gt = ground_truth(family, vocabulary, records)
    lap("assemble")

    vector = pa.list_(pa.float32())
    descriptions = pa.table({
        "description_id": pa.array(range(V), pa.int32()),
        "text": list(vocabulary),
        "embedding": pa.array(d_embed.tolist(), vector),
        "embedded_texts": pa.array(stand_ins, pa.list_(pa.string())),
        "observed": observed,
    })
    constraints = pa.table({
        "constraint_id": [r.id for r in records], "split": [r.split for r in records], "source": [r.source for r in records],
        "style": [r.style for r in records], "text": [r.text for r in records],
        "condensed": [condensed.get(r.id) for r in records], "embedding": pa.array(e_l.tolist(), vector),
        "forbids": pa.array([list(r.forbids) for r in records], pa.list_(pa.string())), "collisions": [r.collisions for r in records],
    })
    rows = np.repeat(np.arange(K), V)
    cols = np.tile(np.arange(V), K)
    cost_table = pa.table({
        "constraint_id": [records[k].id for k in rows], "split": [records[k].split for k in rows],
        "source": [records[k].source for k in rows], "style": [records[k].style for k in rows],
        "description_id": pa.array(cols, pa.int32()),
        "sim": pa.array(sim.ravel(), pa.float32()), "v": pa.array(v.ravel(), pa.float32()),
        "p_yes": pa.array(p_yes.ravel(), pa.float32(), mask=np.isnan(p_yes.ravel())),
        "cost": pa.array(cost.ravel(), pa.float32()),
        "gt_violation": pa.array([gt[k][d] for k, d in zip(rows, cols)], pa.bool_()),
    })
    return descriptions, constraints, cost_table
