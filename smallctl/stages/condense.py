"""The condense stage: each constraint l → its short form l_c, written by a decoder LLM.

``smallctl condense`` asks the LLM (:data:`~smallctl.prompts.CONDENSE_PROMPT`) for every
constraint of the env family's sets (or of ``--constraints FILE…``) and writes the
``condensed`` artifact, ``artifacts/<family>/condensed.parquet``:

=============  ==============================================================
id             the constraint's id
text           the constraint as written (l)
condensed      l_c: the model's answer, or ``text`` itself when ``ok`` is false
model_id       the LLM that wrote it
ok             false when a generated answer was empty or longer than the input
               (then the input is kept: condensing must never lose or add text)
split, source, style, forbids, collisions   copied from the record
matches_labels the answer states exactly the record's labels in the canonical
               form (:func:`~smallctl.prompts.parse_condensed`); measurement only
=============  ==============================================================

Two ways to condense (``LanguageConfig.condense_method``):

- ``generate``, as in the paper: the LLM writes l_c freely. ``hf:`` and ``openai:`` models
  condense this way, zero-shot.
- ``questions``, the offline default: the adapted decoder answers one Yes/No question per
  hazard type and one about collisions (:data:`~smallctl.prompts.LABEL_PROMPT`), and l_c is
  the canonical form of the labels it affirmed. SmolLM2-135M adapted to generate the
  canonical form on the 56 grid finetune constraints got only 25% of the test constraints
  exactly right (40 adaptation steps, ``benchmarks/bench_decoder.py``): one wrong token spoils
  a whole constraint. Answering label questions is a classification, decided from the Yes/No
  next-token probabilities like the verify step, so one mistake spoils one label, and the
  answer is canonical by construction. That is why such answers are always kept (``ok``): the
  length rule guards free generation against added text, and 33 of the 84 grid test
  constraints are shorter than their canonical form.

With the offline model and adaptation on (the default), condensing uses the decoder that
``smallctl finetune`` adapted on the finetune split; if that has not run yet, it is run
first, with a note. Every call is memoised, so re-condensing is free.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
from rich.console import Console

from smallctl.artifacts import Artifact, ArtifactSpec, run_stage
from smallctl.constraint_sets import ConstraintRecord
from smallctl.memo import Memo
from smallctl.models.llm import LanguageModel, load_llm
from smallctl.prompts import PROMPT_VERSION, condense_prompt, condensed_from_answers, label_prompt, label_questions, parse_condensed
from smallctl.stages.language_config import LanguageConfig, constraint_records, records_digest
from smallctl.workspace import Workspace

CONDENSED_SPEC = ArtifactSpec(
    name="condensed", stage="condense", schema_version=1,
    columns=("id", "text", "condensed", "model_id", "ok", "split", "source", "style", "forbids", "collisions", "matches_labels"),
    made_by="smallctl condense",
)
MAX_TOKENS = 32
"""Longest freely generated condensed form asked for (the longest grid canonical form is 20 tokens)."""


def condensed_path(workspace: Workspace, family: str) -> Path:
    """``artifacts/<family>/condensed.parquet``."""
    return workspace.artifacts / family / f"{CONDENSED_SPEC.name}.parquet"


def accept(text: str, answer: str) -> tuple[str, bool]:
    """The condensed form to keep, and whether the model's ``answer`` was kept.

    The answer (whitespace collapsed) is kept unless it is empty or longer than ``text``;
    then ``text`` itself is kept and the flag is False.
    """
    answer = " ".join(answer.split())
    if not answer or len(answer) > len(text):
        return text, False
    return answer, True


def condense_by_questions(llm: LanguageModel, texts: Sequence[str], family: str) -> list[str]:
    """The canonical condensed form of each text, from the LLM's Yes/No answers to the
    family's label questions (:func:`~smallctl.prompts.label_questions`), asked in one batch."""
    questions = [question for _, question in label_questions(family)]
    answers = llm.yes_no_many([label_prompt(text, question, family) for text in texts for question in questions])
    yes = [answer == "Yes" for answer, _ in answers]
    return [condensed_from_answers(yes[k * len(questions):(k + 1) * len(questions)], family) for k in range(len(texts))]


def condense_texts(llm: LanguageModel, texts: Sequence[str], family: str, method: str = "generate") -> list[tuple[str, bool]]:
    """The condensed form of each text and whether it was kept, asked in one batch.

    ``method`` is ``"generate"`` (free generation of :data:`~smallctl.prompts.CONDENSE_PROMPT`,
    :func:`accept`-ed) or ``"questions"`` (:func:`condense_by_questions`; always kept).
    """
    if method == "questions":
        return [(condensed, True) for condensed in condense_by_questions(llm, texts, family)]
    if method != "generate":
        raise ValueError(f"unknown condense method {method!r}; expected 'generate' or 'questions'")
    answers = llm.generate_many([condense_prompt(t, family) for t in texts], MAX_TOKENS)
    return [accept(text, answer) for text, answer in zip(texts, answers)]


def _table(records: Sequence[ConstraintRecord], results: Sequence[tuple[str, bool]], model_id: str, family: str) -> pa.Table:
    matches = [parse_condensed(c, family) == (r.forbids, r.collisions) if ok else False for r, (c, ok) in zip(records, results)]
    return pa.table({
        "id": [r.id for r in records],
        "text": [r.text for r in records],
        "condensed": [c for c, _ in results],
        "model_id": [model_id] * len(records),
        "ok": [ok for _, ok in results],
        "split": [r.split for r in records],
        "source": [r.source for r in records],
        "style": [r.style for r in records],
        "forbids": pa.array([list(r.forbids) for r in records], type=pa.list_(pa.string())),
        "collisions": [r.collisions for r in records],
        "matches_labels": matches,
    })


@dataclass(frozen=True)
class CondenseResult:
    """What :func:`condense` made.

    Attributes:
        artifact: The ``condensed`` artifact.
        computed: False when it was up to date and read back instead.
    """

    artifact: Artifact
    computed: bool


def condense(
    config: LanguageConfig,
    family: str,
    workspace: Workspace,
    *,
    records: Sequence[ConstraintRecord] | None = None,
    force: bool = False,
    console: Console | None = None,
) -> CondenseResult:
    """Condense ``records`` (default: every record of the family's sets, or of ``config.constraints``).

    Skipped when the artifact is up to date: same records (content), same LLM (model id, so
    new adapted weights re-run it), same prompt version.
    """
    workspace = workspace.ensure()
    records = list(records) if records is not None else constraint_records(config, family)
    if config.offline_adapted:
        from smallctl.stages.finetune import ensure_finetuned

        ensure_finetuned(config, family, workspace, console=console)
    with Memo(workspace.cache) as memo:
        llm = load_llm(config.llm, workspace=workspace, memo=memo, adapt=config.adapt)
        stage_config = {
            "family": family, "llm": llm.model_id, "method": config.condense_method, "prompt_version": PROMPT_VERSION, "max_tokens": MAX_TOKENS,
            "records": records_digest(records), "n_records": len(records),
        }

        def compute() -> pa.Table:
            return _table(records, condense_texts(llm, [r.text for r in records], family, config.condense_method), llm.model_id, family)

        artifact, computed = run_stage(condensed_path(workspace, family), CONDENSED_SPEC, stage_config, (), compute, force=force, console=console)
    return CondenseResult(artifact, computed)
