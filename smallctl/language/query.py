"""The cost stage: ĉ for one (constraint, description) pair, for a quick check by hand.

The same computation as one cell of the precompute table (:mod:`smallctl.language.stages.precompute`):
condense l → l_c (unless ``no_condense``), sim = (1 + cos(E_l, E_o)) / 2 with the fine-tuned
encoder (unless ``no_finetune``), v from the verifier's Yes/No answer (unless ``no_verify``),
ĉ = v · sim. The description may be any text, not only one from an env's vocabulary. Models
missing from the workspace are built first by the resolver (:mod:`smallctl.language.pipeline`), with a
note, as in the other stages; models already in the workspace are used as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

from rich.console import Console

from smallctl.core.artifacts import read_artifact
from smallctl.core.errors import ConfigError
from smallctl.core.memo import Memo
from smallctl.core.workspace import Workspace
from smallctl.language.config import LanguageConfig
from smallctl.language.models.encoder import DEFAULT_LAYERS, load_encoder
from smallctl.language.pipeline import ensure_built, judge_stage
from smallctl.language.stages.condense import condense_texts, load_condenser
from smallctl.language.stages.finetune import encoder_folder
from smallctl.language.stages.judges import judge_path, judge_spec, read_report, verifier_judge
from smallctl.language.stages.precompute import SIM_MAPPING, load_verifier, similarity


@dataclass(frozen=True)
class PairCost:
    """The predicted cost of one pair and how it came about.

    Attributes:
        constraint: l, as given.
        condensed: l_c (l itself with ``no_condense``, or when condensing was rejected).
        condensed_ok: Whether the model's condensed answer was kept (see ``condense.accept``).
        description: The observation text, as given.
        sim: (1 + cos(E_l, E_o)) / 2.
        p_yes: The verifier's Yes-probability, or None with ``no_verify``.
        v: 1 if the verifier said Yes (always 1 with ``no_verify``), else 0.
        cost: ĉ = v · sim.
        encoder: Model id of the encoder used.
        condenser: Model id of the model that condensed (the offline labeler or a decoder
            LLM), or None with ``no_condense``.
        verifier: Model id of the verifier (the offline cross-encoder or a decoder LLM), or
            None with ``no_verify``.
        variant: The ablation variant name.
        judges: With the offline models, what each one used here is and how well it did on the
            finetune corpus's validation part (the scores of the epoch kept, from its training
            report): ``{"labeler": {"model": …, "epoch": …, "validation": {…}}, …}``; None
            with a decoder LLM.
    """

    constraint: str
    condensed: str
    condensed_ok: bool
    description: str
    sim: float
    p_yes: float | None
    v: int
    cost: float
    encoder: str
    condenser: str | None
    verifier: str | None
    variant: str
    judges: dict[str, dict[str, object]] | None = None

    def as_dict(self) -> dict[str, object]:
        """JSON-ready fields, with the mapping used for sim."""
        return {**self.__dict__, "sim_mapping": SIM_MAPPING}


def pair_cost(
    config: LanguageConfig,
    family: str,
    constraint: str,
    description: str,
    workspace: Workspace,
    *,
    console: Console | None = None,
) -> PairCost:
    """ĉ for ``constraint`` and ``description`` under ``config`` (its ablation flags included)."""
    if not constraint.strip() or not description.strip():
        raise ConfigError(
            "the constraint and the description must be non-empty",
            'e.g. smallctl cost "Avoid lava." "Agent is on a lava tile."',
        )
    if config.no_descriptor:
        raise ConfigError(
            "--no-descriptor does not apply to one given description",
            "pass the raw text you want as the DESCRIPTION instead",
        )

    workspace = workspace.ensure()
    verifier_name = verifier_judge(config.no_condense)
    models = {
        "encoder": not config.no_finetune,
        "labeler": config.offline and not config.no_condense,
        verifier_name: config.offline and not config.no_verify,
    }
    ensure_built(
        [judge_stage(name) for name, needed in models.items() if needed],
        config,
        workspace,
        family=family,
        console=console,
    )
    with Memo(workspace.cache) as memo:
        condenser = None if config.no_condense else load_condenser(config, family, workspace, memo)
        condensed, ok = (constraint, False) if condenser is None else condense_texts(condenser, [constraint], family)[0]
        encoder = load_encoder(
            config.encoder if config.no_finetune else str(encoder_folder(workspace, family)), memo=memo
        )
        e_l, e_o = encoder.encode([condensed, description])
        sim = float(similarity(e_l @ e_o))
        p_yes = None
        v = 1
        verifier = None if config.no_verify else load_verifier(config, family, workspace, memo)
        if verifier is not None:
            answer, p_yes = verifier.answers([(condensed, description)])[0]
            v = int(answer == "Yes")
        return PairCost(
            constraint=constraint,
            condensed=condensed,
            condensed_ok=ok,
            description=description,
            sim=sim,
            p_yes=p_yes,
            v=v,
            cost=v * sim,
            encoder=encoder.model_id,
            condenser=None if condenser is None else condenser.model_id,
            verifier=None if verifier is None else verifier.model_id,
            variant=config.variant,
            judges=judge_summaries(family, workspace, [name for name in ("labeler", verifier_name) if models[name]])
            if config.offline
            else None,
        )


JUDGE_MODELS = {
    "labeler": (
        "multi-label classifier, one Yes/No output per label question (smallctl.language.models.label_classifier)"
    ),
    "verifier": "cross-encoder over (condensed constraint, description), trained with CrossEncoderTrainer "
    "(smallctl.language.models.cross_encoder)",
    "raw-verifier": "cross-encoder over (raw constraint, description), trained with CrossEncoderTrainer "
    "(smallctl.language.models.cross_encoder)",
}
"""What each offline judge is, in one line (for ``smallctl cost --json``), after its size."""


def judge_summaries(family: str, workspace: Workspace, judges: list[str]) -> dict[str, dict[str, object]]:
    """Per offline judge: what it is (with how many of MiniLM-L6's layers it keeps and trains),
    the epoch kept and its validation scores at that epoch."""
    out: dict[str, dict[str, object]] = {}
    for judge in judges:
        artifact = read_artifact(judge_path(workspace, family, judge), judge_spec(judge))  # type: ignore[arg-type]
        report = read_report(artifact)
        training = artifact.config.get("training", {})
        layers, trained = training.get("layers", DEFAULT_LAYERS), training.get("trainable_layers", DEFAULT_LAYERS)
        size = f"MiniLM-L6 ({layers} of its {DEFAULT_LAYERS} layers, the top {trained} trained)"
        out[judge] = {
            "model": f"{size} {JUDGE_MODELS[judge]}",
            "epoch": report.epoch,
            "validation": report.validation.get(str(report.epoch), {}),
        }
    return out
