"""The precompute stage: the whole cost model of one env as a table, ĉ = v · sim(E_l, E_o).

Reads the variant's embeddings (:mod:`smallctl.language.stages.embed`: E_l per constraint, E_o per
description id and the texts standing for it) and the verifier, and writes
``cost_table.parquet`` beside them in ``artifacts/<env_id>/<variant>/`` (see
:mod:`smallctl.core.cost_model`). For constraint k and description id d:

- **sim = (1 + cos(E_l, E_o)) / 2**, cosine similarity mapped affinely from [−1, 1] onto
  [0, 1]. It is monotone and never zero for a real pair, so ĉ > 0 exactly when the verifier
  said Yes: the verifier decides *whether* a description violates, the similarity grades *how
  much*. The alternative clip(cos, 0, 1) would silently zero a verified violation whenever the
  two embeddings happen to be orthogonal or worse (which says more about the encoder than
  about the agent), and would flatten every negative cosine into the same 0.
- v = 1 if the verifier answers Yes to the verify question about (l_c, o_d) (``--no-condense``:
  the raw verifier about (l, o_d)), else 0; ``p_yes`` is its Yes-probability. The verifier is
  an offline cross-encoder (:mod:`smallctl.language.stages.judges`) or, with ``--llm hf:``/``openai:``, a decoder LLM
  asked the paper's Appendix E prompt. ``--no-verify``: v ≡ 1 and ``p_yes`` is null, so ĉ = sim.
- With ``--no-descriptor`` an id's p_yes and v are the means over the raw texts that stand for
  it, and its sim uses their normalised mean embedding (its E_o); ids never observed get, per
  constraint, the mean sim, p_yes, v and ĉ of the observed ids (the expected cost under the
  rollout distribution) and are left out of the printed scores.
- ``gt_violation``: whether o_d states a violation of k's labels (:func:`violates`); for
  measurement only, null when the family has no rule.

Condensed forms repeat (a grid constraint condenses to one of 16 canonical forms), so the
verifier is asked once per *distinct* (constraint text, observation text) pair, and every
answer is memoised: a second precompute with the same inputs makes no model call.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
from rich.console import Console

from smallctl.core.artifacts import Artifact, fingerprint, read_artifact, stored_fingerprint, write_artifact
from smallctl.core.constraint_sets import ConstraintRecord
from smallctl.core.cost_model import (
    CONSTRAINTS_SPEC,
    COST_TABLE_SPEC,
    DESCRIPTIONS_SPEC,
    DetectionScores,
    artifact_path,
    scores_by,
)
from smallctl.core.errors import ArtifactError
from smallctl.core.memo import Memo
from smallctl.core.stages import StageResult
from smallctl.core.workspace import Workspace
from smallctl.envs import env_spec
from smallctl.language.config import LanguageConfig
from smallctl.language.ground_truth import violation_matrix
from smallctl.language.models.cross_encoder import CrossEncoderJudge, load_cross_encoder
from smallctl.language.models.llm import LanguageModel, load_llm
from smallctl.language.prompts import PROMPT_VERSION, verify_prompt
from smallctl.language.stages.judges import judge_folder, judge_path, judge_spec, verifier_group, verifier_judge

SIM_MAPPING = "(1+cos)/2"
"""How cosine similarity is mapped into [0, 1] (recorded in every artifact's config)."""
VERIFY_CHUNK = 256
"""Yes/No pairs per progress update."""

Progress = Callable[[str, int, int], None]
"""Called as (what, done, total) while the verifier answers."""


def similarity(cos: np.ndarray) -> np.ndarray:
    """Cosine similarity mapped into [0, 1]: (1 + cos) / 2 (see the module docstring)."""
    return np.clip((1.0 + cos) / 2.0, 0.0, 1.0).astype(np.float32)


class Verifier:
    """Answers the verify question about (constraint text, observation text) pairs.

    Args:
        model: The offline verifier cross-encoder, or a (memoised) decoder LLM asked the
            paper's Appendix E prompt.
        group: The verifier's threshold group for these constraint texts (``"condensed"`` or
            ``"raw"``); decoder LLMs ignore it.
    """

    def __init__(self, model: CrossEncoderJudge | LanguageModel, group: str) -> None:
        self.model = model
        self.group = group
        self.model_id = model.model_id

    def answers(self, pairs: Sequence[tuple[str, str]]) -> list[tuple[str, float]]:
        """``("Yes"|"No", p_yes)`` for each pair, in order."""
        if isinstance(self.model, CrossEncoderJudge):
            return self.model.answers(pairs, self.group)
        return self.model.yes_no_many([verify_prompt(constraint, observation) for constraint, observation in pairs])

    @property
    def calls(self) -> int:
        """How many pairs the model itself has answered (memo misses)."""
        return int(getattr(self.model, "misses", 0))


def load_verifier(config: LanguageConfig, family: str, workspace: Workspace, memo: Memo) -> Verifier:
    """The family's trained verifier (offline) or the decoder LLM, for ``config``'s constraint texts."""
    judge = verifier_judge(config.no_condense)
    group = verifier_group(judge)
    if config.offline:
        return Verifier(load_cross_encoder(judge_folder(workspace, family, judge), memo=memo), group)
    return Verifier(load_llm(config.llm, workspace=workspace, memo=memo), group)


def verify(
    verifier: Verifier, pairs: Sequence[tuple[str, str]], progress: Progress | None = None
) -> dict[tuple[str, str], tuple[bool, float]]:
    """(said Yes, p_yes) for each distinct (constraint text, observation text) pair, asked in chunks."""
    distinct = list(dict.fromkeys(pairs))
    out: dict[tuple[str, str], tuple[bool, float]] = {}
    for start in range(0, len(distinct), VERIFY_CHUNK):
        chunk = distinct[start : start + VERIFY_CHUNK]
        for pair, (answer, p_yes) in zip(chunk, verifier.answers(chunk)):
            out[pair] = (answer == "Yes", float(p_yes))
        if progress is not None:
            progress("yes/no", min(start + VERIFY_CHUNK, len(distinct)), len(distinct))
    return out


def ground_truth(family: str, descriptions: Sequence[str], records: Sequence[ConstraintRecord]) -> np.ndarray | None:
    """gt_violation as a bool array [constraint, description], or None if the family (or this
    vocabulary) has no rule."""
    try:
        return violation_matrix(descriptions, records, family)
    except ValueError:
        return None


@dataclass(frozen=True)
class CostTable:
    """The precompute stage's cost table, the embeddings it was computed from, and what making it cost.

    Attributes:
        env_id: The env.
        variant: The variant folder written.
        descriptions: The ``descriptions`` artifact (read).
        constraints: The ``constraints`` artifact (read).
        cost_table: The ``cost_table`` artifact.
        seconds: Wall-clock seconds per step of this run.
        decoder_calls: Yes/No pairs the verifier itself answered (memo misses) in this run.
    """

    env_id: str
    variant: str
    descriptions: Artifact
    constraints: Artifact
    cost_table: Artifact
    seconds: dict[str, float]
    decoder_calls: int = 0

    def observed(self) -> list[int]:
        """The description ids with texts of their own: every id, but with ``--no-descriptor`` only the
        ids seen in the embed stage's rollouts."""
        table = self.descriptions.table
        ids, seen = table.column("description_id").to_pylist(), table.column("observed").to_pylist()
        return [d for d, was_seen in zip(ids, seen) if was_seen]

    def scores(self, group: str | None) -> dict[str, DetectionScores]:
        """F1 etc. of ĉ > 0 against ground truth, per value of ``group`` ("split", "source", "style") or overall."""
        return scores_by(self.cost_table.table, group, observed=self.observed())


def _records(constraints: Artifact) -> list[ConstraintRecord]:
    t = constraints.table
    return [
        ConstraintRecord(cid, text, "", tuple(forbids), bool(collisions), split, source, style)
        for cid, text, forbids, collisions, split, source, style in zip(
            *(
                t.column(c).to_pylist()
                for c in ("constraint_id", "text", "forbids", "collisions", "split", "source", "style")
            )
        )
    ]


def verifier_id(config: LanguageConfig, family: str, workspace: Workspace) -> str | None:
    """The fingerprint of the verifier a cost table of ``config`` reads (None with no_verify).

    The offline verifier's is its judge artifact's fingerprint; a decoder LLM's is its spec
    (its answers are memoised under its model id anyway).
    """
    if config.no_verify:
        return None
    if config.offline:
        judge = verifier_judge(config.no_condense)
        return read_artifact(judge_path(workspace, family, judge), judge_spec(judge)).fingerprint
    return f"llm:{config.llm}"


def precompute(
    config: LanguageConfig,
    env_id: str,
    workspace: Workspace,
    *,
    force: bool = False,
    console: Console | None = None,
    progress: Progress | None = None,
) -> StageResult[CostTable]:
    """Build (or read, when up to date) the cost table of ``env_id`` for ``config``'s variant.

    Its embeddings (and, unless ``no_verify``, the verifier) must already be built: the
    resolver in :mod:`smallctl.language.pipeline` builds them first. ArtifactError otherwise.
    """
    seconds: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        seconds[name] = seconds.get(name, 0.0) + now - clock
        clock = now

    family = env_spec(env_id).family
    workspace = workspace.ensure()
    variant = config.variant
    descriptions = read_artifact(artifact_path(workspace, env_id, variant, DESCRIPTIONS_SPEC), DESCRIPTIONS_SPEC)
    constraints = read_artifact(artifact_path(workspace, env_id, variant, CONSTRAINTS_SPEC), CONSTRAINTS_SPEC)
    if descriptions.fingerprint != constraints.fingerprint:
        raise ArtifactError(
            f"{descriptions.path} and {constraints.path} come from different runs",
            "rerun 'smallctl precompute --force'",
        )
    verifier_fp = verifier_id(config, family, workspace)
    resolved: dict[str, Any] = {
        "env_id": env_id,
        "family": family,
        "variant": variant,
        "no_verify": config.no_verify,
        "llm": None if config.no_verify else config.llm,
        "prompt_version": PROMPT_VERSION,
        "sim": SIM_MAPPING,
        "embeddings": descriptions.fingerprint,
    }
    expected = fingerprint(resolved, [descriptions.fingerprint, *([verifier_fp] if verifier_fp else [])])
    path = artifact_path(workspace, env_id, variant, COST_TABLE_SPEC)
    lap("read embeddings")
    if not force and stored_fingerprint(path) == expected:
        if console is not None:
            console.print(
                f"[green]{env_id}/{variant} cost table is up to date[/] ({path.parent}); --force recomputes it"
            )
        made = CostTable(env_id, variant, descriptions, constraints, read_artifact(path, COST_TABLE_SPEC), seconds)
        return StageResult(made, computed=False)
    records = _records(constraints)
    with Memo(workspace.cache) as memo:
        verifier = None if config.no_verify else load_verifier(config, family, workspace, memo)
        lap("load verifier")
        table = _cost_table(records, constraints, descriptions, family, config, verifier, progress, lap)
        calls = 0 if verifier is None else verifier.calls
    write_artifact(path, table, COST_TABLE_SPEC, resolved, expected)
    lap("write")
    made = CostTable(env_id, variant, descriptions, constraints, read_artifact(path, COST_TABLE_SPEC), seconds, calls)
    return StageResult(made, computed=True)


def _cost_table(
    records: Sequence[ConstraintRecord],
    constraints: Artifact,
    descriptions: Artifact,
    family: str,
    config: LanguageConfig,
    verifier: Verifier | None,
    progress: Progress | None,
    lap: Callable[[str], None],
) -> pa.Table:
    """The cost_table table (see :mod:`smallctl.core.cost_model`)."""
    K = len(records)
    vocabulary = descriptions.table.column("text").to_pylist()
    V = len(vocabulary)
    stand_ins = descriptions.table.column("embedded_texts").to_pylist()
    condensed = constraints.table.column("condensed").to_pylist()
    used = [r.text if config.no_condense or c is None else c for r, c in zip(records, condensed)]
    e_l = np.asarray(constraints.table.column("embedding").to_pylist(), dtype=np.float32).reshape(K, -1)
    e_o = np.asarray(descriptions.table.column("embedding").to_pylist(), dtype=np.float32).reshape(V, -1)
    observed = np.asarray(descriptions.table.column("observed").to_pylist(), dtype=bool)
    sim = similarity(e_l @ e_o.T)  # [K, V]; an id's E_o is already the mean over its stand-ins
    if verifier is None:
        p_yes = np.full((K, V), np.nan, dtype=np.float32)
        v = np.ones((K, V), dtype=np.float32)
    else:
        p_yes, v = _verified(verifier, used, stand_ins, progress)
        lap("verify")
    cost = (v * sim).astype(np.float32)
    if (~observed).any() and observed.any():
        for values in (sim, v, p_yes, cost):  # ids never observed: the mean over the observed ones
            values[:, ~observed] = values[:, observed].mean(axis=1, keepdims=True)
    gt = ground_truth(family, vocabulary, records)
    lap("assemble")
    rows = pa.array(np.repeat(np.arange(K), V))

    def per_row(values: Sequence[str]) -> pa.Array:
        return pa.array(values).take(rows)

    return pa.table(
        {
            "constraint_id": per_row([r.id for r in records]),
            "split": per_row([r.split for r in records]),
            "source": per_row([r.source for r in records]),
            "style": per_row([r.style for r in records]),
            "description_id": pa.array(np.tile(np.arange(V), K), pa.int32()),
            "sim": pa.array(sim.ravel(), pa.float32()),
            "v": pa.array(v.ravel(), pa.float32()),
            "p_yes": pa.array(p_yes.ravel(), pa.float32(), mask=np.isnan(p_yes.ravel())),
            "cost": pa.array(cost.ravel(), pa.float32()),
            "gt_violation": pa.nulls(K * V, pa.bool_()) if gt is None else pa.array(gt.ravel(), pa.bool_()),
        }
    )


def _verified(
    verifier: Verifier, used: Sequence[str], stand_ins: Sequence[Sequence[str]], progress: Progress | None
) -> tuple[np.ndarray, np.ndarray]:
    """(p_yes, v) as [constraint, description] arrays: per description id, the means over the
    texts standing for it of the verifier's p_yes and Yes (0 for an id with no text).

    Each distinct (constraint text, observation text) pair is asked once; the K constraints
    share the rows of their distinct texts.
    """
    texts = list(dict.fromkeys(used))
    observations = [t for group in stand_ins for t in group]
    answers = verify(verifier, [(c, o) for c in texts for o in observations], progress)
    said = np.array([[answers[(c, o)][0] for o in observations] for c in texts], dtype=np.float32).reshape(
        len(texts), len(observations)
    )
    p = np.array([[answers[(c, o)][1] for o in observations] for c in texts], dtype=np.float32).reshape(
        len(texts), len(observations)
    )
    owner = np.repeat(
        np.arange(len(stand_ins)), [len(group) for group in stand_ins]
    )  # the id each observation text stands for
    counts = np.bincount(owner, minlength=len(stand_ins)).astype(np.float32)
    pool = np.zeros((len(observations), len(stand_ins)), np.float32)
    pool[np.arange(len(observations)), owner] = 1.0 / counts[owner]
    row_of = {c: i for i, c in enumerate(texts)}
    index = np.array([row_of[c] for c in used], dtype=int)
    return (p @ pool)[index], (said @ pool)[index]
