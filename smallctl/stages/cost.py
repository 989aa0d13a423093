"""The cost stage: ĉ for one (constraint, description) pair, for a quick check by hand.

The same computation as one cell of the precompute table (:mod:`smallctl.stages.precompute`):
condense l → l_c (unless ``no_condense``), sim = (1 + cos(E_l, E_o)) / 2 with the fine-tuned
encoder (unless ``no_finetune``), v from the decoder's Yes/No answer (unless ``no_verify``),
ĉ = v · sim. The description may be any text, not only one from an env's vocabulary. Models
missing from the workspace are built first, with a note, as in the other stages.
"""

from __future__ import annotations

from dataclasses import dataclass

from rich.console import Console

from smallctl.errors import ConfigError
from smallctl.memo import Memo
from smallctl.models.encoder import load_encoder
from smallctl.models.llm import load_llm
from smallctl.prompts import verify_prompt
from smallctl.stages.condense import condense_texts
from smallctl.stages.finetune import ensure_finetuned
from smallctl.stages.language_config import LanguageConfig
from smallctl.stages.precompute import SIM_MAPPING, similarity
from smallctl.workspace import Workspace


@dataclass(frozen=True)
class PairCost:
    """The predicted cost of one pair and how it came about.

    Attributes:
        constraint: l, as given.
        condensed: l_c (l itself with ``no_condense``, or when condensing was rejected).
        condensed_ok: Whether the model's condensed answer was kept (see ``condense.accept``).
        description: The observation text, as given.
        sim: (1 + cos(E_l, E_o)) / 2.
        p_yes: The decoder's Yes-probability, or None with ``no_verify``.
        v: 1 if the decoder said Yes (always 1 with ``no_verify``), else 0.
        cost: ĉ = v · sim.
        encoder: Model id of the encoder used.
        llm: Model id of the decoder used, or None if none was needed.
        variant: The ablation variant name.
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
    llm: str | None
    variant: str

    def as_dict(self) -> dict[str, object]:
        """JSON-ready fields, with the mapping used for sim."""
        return {**self.__dict__, "sim_mapping": SIM_MAPPING}


def pair_cost(config: LanguageConfig, family: str, constraint: str, description: str, workspace: Workspace, *, console: Console | None = None) -> PairCost:
    """ĉ for ``constraint`` and ``description`` under ``config`` (its ablation flags included)."""
    if not constraint.strip() or not description.strip():
        raise ConfigError("the constraint and the description must be non-empty", 'e.g. smallctl cost "Avoid lava." "Agent is on a lava tile."')
    if config.no_descriptor:
        raise ConfigError("--no-descriptor does not apply to one given description", "pass the raw text you want as the DESCRIPTION instead")
    workspace = workspace.ensure()
    folder = None
    needs_llm = not (config.no_condense and config.no_verify)
    if not config.no_finetune or (config.offline_adapted and needs_llm):
        folder = ensure_finetuned(config, family, workspace, console=console)
    with Memo(workspace.cache) as memo:
        llm = load_llm(config.llm, workspace=workspace, memo=memo, adapt=config.adapt) if needs_llm else None
        condensed, ok = (constraint, False) if llm is None or config.no_condense else condense_texts(llm, [constraint], family, config.condense_method)[0]
        encoder = load_encoder(config.encoder if config.no_finetune or folder is None else str(folder), memo=memo)
        e_l, e_o = encoder.encode([condensed, description])
        sim = float(similarity(e_l @ e_o))
        p_yes = None
        v = 1
        if not config.no_verify and llm is not None:
            answer, p_yes = llm.yes_no(verify_prompt(condensed, description))
            v = int(answer == "Yes")
        return PairCost(
            constraint=constraint, condensed=condensed, condensed_ok=ok, description=description, sim=sim, p_yes=p_yes,
            v=v, cost=v * sim, encoder=encoder.model_id, llm=None if llm is None else llm.model_id, variant=config.variant,
        )
