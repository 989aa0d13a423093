"""The language chain as one declared list of stages, and the resolver that builds what is missing.

Data flow one way, and a newcomer can read the stages in this order::

    corpus ──> encoder ─────────────────────┐
       │                                    v
       ├──> labeler ──> condensed ──> embeddings ──> cost_table
       │                                                 ^
       ├──> verifier ────────────────────────────────────┤
       └──> raw_verifier (only for --no-condense) ───────┘

- ``corpus`` (:mod:`smallctl.language.stages.corpus`): the family's finetune corpus, generated
  constraints plus the hand-written ``finetune`` split, with a validation part;
- ``encoder`` (:mod:`smallctl.language.stages.finetune`): the sentence encoder, triplet fine-tuned;
- ``labeler``, ``verifier``, ``raw_verifier`` (:mod:`smallctl.language.stages.judges`): the offline
  judges (the raw verifier verifies raw constraint texts, for ``--no-condense``);
- ``condensed`` (:mod:`smallctl.language.stages.condense`): l → l_c for every constraint;
- ``embeddings`` (:mod:`smallctl.language.stages.embed`): E_l and E_o of one env's cost-table variant;
- ``cost_table`` (:mod:`smallctl.language.stages.precompute`): ĉ = v · sim for that variant.

Each :class:`Stage` declares the stages it reads, which may depend on the config: an ablation
drops an input (``--no-finetune`` the encoder, ``--no-condense`` the condensed forms,
``--no-verify`` the verifier; ``--no-condense`` swaps the verifier for the raw verifier) and
a decoder LLM (``--llm hf:``/``openai:``) replaces the judges. No stage calls another:
:func:`build` walks the declarations, runs every stage a target needs in order, and each
stage skips itself when its fingerprint (its config and its inputs' fingerprints) is what it
stored. Training algorithms that never read ĉ need only ``embeddings``, so they never wait for
the verifier.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

from rich.console import Console

from smallctl.core.cost_model import CONSTRAINTS_SPEC, COST_TABLE_SPEC, CostModel, artifact_path, read_cost_model
from smallctl.core.errors import ConfigError
from smallctl.core.stages import StageResult
from smallctl.core.workspace import Workspace
from smallctl.envs.registry import env_spec
from smallctl.language import stage_times
from smallctl.language.chain_display import ChainDisplay, announcement
from smallctl.language.config import LanguageConfig, constraint_records, parse_variant, variant_set
from smallctl.language.models.training import CrossEncoderConfig, LabelClassifierConfig
from smallctl.language.stages import condense, corpus, embed, finetune, judges, precompute
from smallctl.language.stages.named_sets import resolve_set

Scope = Literal["family", "env"]


@dataclass(frozen=True)
class Request:
    """What one stage run is asked for.

    Attributes:
        config: The language chain's settings.
        family: The env family.
        env_id: The env, for the per-env stages (None for the per-family ones).
        workspace: Where artifacts and models live.
        force: Rebuild even when up to date (only the stages named in :func:`build`'s ``force``).
        console: Where notes go, or None.
        progress: Progress callback of the stage, or None.
    """

    config: LanguageConfig
    family: str
    env_id: str | None
    workspace: Workspace
    force: bool = False
    console: Console | None = None
    progress: Callable[..., None] | None = None


@dataclass(frozen=True)
class Stage:
    """One declared stage of the chain.

    Attributes:
        name: Its name, e.g. ``"condensed"``.
        scope: Whether it is built once per env family or per env (and variant).
        reads: The names of the stages whose outputs it reads, under a config.
        output: Where its main output lives (to tell "missing" from "stale" in notes).
        run: Runs the stage function (which skips itself when up to date).
    """

    name: str
    scope: Scope
    reads: Callable[[LanguageConfig], tuple[str, ...]]
    output: Callable[[Request], Path]
    run: Callable[[Request], StageResult[Any]]


def corpus_config(config: LanguageConfig) -> corpus.CorpusConfig:
    """The corpus settings a language config implies."""
    return corpus.CorpusConfig(size=config.corpus_size, seed=config.seed)


def judge_config(config: LanguageConfig) -> judges.JudgeConfig:
    """The judges' settings a language config implies."""
    return judges.JudgeConfig(
        labeler=LabelClassifierConfig(max_epochs=config.labeler_epochs, seed=config.seed),
        verifier=CrossEncoderConfig(max_epochs=config.verifier_epochs, seed=config.seed),
        max_pairs=config.judge_pairs,
        seed=config.seed,
    )


def judge_stage(judge: judges.Judge) -> str:
    """The stage that trains a judge: its name with ``_`` for ``-`` (``raw-verifier`` → ``raw_verifier``)."""
    return judge.replace("-", "_")


def _judge(judge: judges.Judge) -> Stage:
    return Stage(
        judge_stage(judge),
        "family",
        lambda c: ("corpus",),
        lambda r: judges.judge_path(r.workspace, r.family, judge),
        lambda r: judges.train_judge(
            judge, r.family, r.workspace, judge_config(r.config), force=r.force, console=r.console, progress=r.progress
        ),
    )


def _cost_table_reads(config: LanguageConfig) -> tuple[str, ...]:
    verifier = (
        () if config.no_verify or not config.offline else (judge_stage(judges.verifier_judge(config.no_condense)),)
    )
    return ("embeddings", *verifier)


def _variant_path(spec: Any) -> Callable[[Request], Path]:
    return lambda r: artifact_path(r.workspace, r.env_id or "", r.config.variant, spec)


STAGES: tuple[Stage, ...] = (
    Stage(
        "corpus",
        "family",
        lambda c: (),
        lambda r: corpus.corpus_path(r.workspace, r.family),
        lambda r: corpus.build_corpus(corpus_config(r.config), r.family, r.workspace, force=r.force, console=r.console),
    ),
    Stage(
        "encoder",
        "family",
        lambda c: ("corpus",),
        lambda r: finetune.finetune_path(r.workspace, r.family),
        lambda r: finetune.finetune(
            r.config, r.family, r.workspace, force=r.force, console=r.console, progress=r.progress
        ),
    ),
    _judge("labeler"),
    _judge("verifier"),
    _judge("raw-verifier"),
    Stage(
        "condensed",
        "family",
        lambda c: ("labeler",) if c.offline else (),
        lambda r: condense.condensed_path(r.workspace, r.family, r.config.constraint_set),
        lambda r: condense.condense(r.config, r.family, r.workspace, force=r.force, console=r.console),
    ),
    Stage(
        "embeddings",
        "env",
        lambda c: (() if c.no_finetune else ("encoder",)) + (() if c.no_condense else ("condensed",)),
        _variant_path(CONSTRAINTS_SPEC),
        lambda r: embed.embed(r.config, r.env_id or "", r.workspace, force=r.force, console=r.console),
    ),
    Stage(
        "cost_table",
        "env",
        _cost_table_reads,
        _variant_path(COST_TABLE_SPEC),
        lambda r: precompute.precompute(
            r.config, r.env_id or "", r.workspace, force=r.force, console=r.console, progress=r.progress
        ),
    ),
)
"""The whole chain, in an order in which every stage comes after the stages it reads."""

_BY_NAME = {stage.name: stage for stage in STAGES}


def plan(target: str, config: LanguageConfig) -> list[str]:
    """The stages ``target`` needs under ``config``, itself last, each after what it reads."""
    if target not in _BY_NAME:
        raise ConfigError(f"unknown pipeline stage {target!r}", f"use one of {', '.join(_BY_NAME)}")
    needed: set[str] = set()

    def visit(name: str) -> None:
        if name not in needed:
            needed.add(name)
            for upstream in _BY_NAME[name].reads(config):
                visit(upstream)

    visit(target)
    return [stage.name for stage in STAGES if stage.name in needed]


def plan_all(targets: Sequence[str], config: LanguageConfig) -> list[str]:
    """The stages any of ``targets`` needs under ``config``, in chain order."""
    needed = {name for target in targets for name in plan(target, config)}
    return [stage.name for stage in STAGES if stage.name in needed]


MODEL_STAGES = ("corpus", "encoder", "labeler", "verifier", "raw_verifier")
"""The family's models, shared by every constraint set: built for a user's set with the shipped
set's config, so scoring a set never retrains them (unless they are the build's targets)."""


def build(
    target: str | Sequence[str],
    config: LanguageConfig,
    workspace: Workspace,
    *,
    family: str | None = None,
    env_id: str | None = None,
    force: tuple[str, ...] = (),
    console: Console | None = None,
    progress: Callable[[str], Callable[..., None] | None] | None = None,
    seconds: dict[str, float] | None = None,
) -> dict[str, StageResult[Any]]:
    """Run every stage ``target`` (one name or several) needs, in order; return each stage's result by name.

    With a console, stages that are missing are announced first, in one line with the time they
    are expected to take (:mod:`smallctl.language.stage_times`), and every stage shows a progress bar
    while it runs (:mod:`smallctl.language.chain_display`); each stage that computed records its time.

    Args:
        target: The stage wanted, e.g. ``"cost_table"``, or several.
        config: The language chain's settings; with a user's constraint set
            (:mod:`smallctl.language.stages.named_sets`) the set is stored in the workspace first.
        workspace: Where artifacts and models live.
        family: The env family (taken from ``env_id`` when None).
        env_id: The env, needed for the per-env stages.
        force: Stages to rebuild even when up to date.
        console: Where notes and progress go (a note for every upstream stage built because it was missing).
        progress: Given a stage name, that stage's progress callback (or None).
        seconds: If given, receives each stage's wall-clock seconds (up-to-date stages too).
    """
    targets = (target,) if isinstance(target, str) else tuple(target)
    workspace = workspace.ensure()
    family = family or (env_spec(env_id).family if env_id else None)
    if family is None:
        raise ValueError("build needs an env family or an env id")
    config, stored = resolve_set(config, workspace)
    if config.constraints is not None:
        constraint_records(config, family)  # a malformed file fails now, before any stage runs
    names = plan_all(targets, config)
    requests: dict[str, Request] = {}
    for name in names:
        stage = _BY_NAME[name]
        if stage.scope == "env" and env_id is None:
            raise ConfigError(f"the {name} stage is built per env", "pass --env ENV")
        own = config.shipped if name in MODEL_STAGES and name not in targets else config
        requests[name] = Request(
            own, family, env_id, workspace, name in force, console, progress(name) if progress else None
        )
    missing = [name for name in names if not _BY_NAME[name].output(requests[name]).exists()]
    expected = stage_times.estimate(workspace, family, missing)
    if console is not None and missing:
        console.print(f"[bold]{announcement(family, expected)}[/]", highlight=False)
    if stored and console is not None:
        console.print(
            f"stored constraint set {config.constraint_set!r} as {config.constraints[0]}; its tables go beside the "
            "shipped ones "
            f"(select it with --constraint-set {config.constraint_set})",
            highlight=False,
            soft_wrap=True,
        )
    results: dict[str, StageResult[Any]] = {}
    with ChainDisplay(console) as display:
        for name in names:
            stage, request = _BY_NAME[name], requests[name]
            where = family if stage.scope == "family" else env_id or family
            if name not in targets and console is not None and name in missing:
                console.print(f"[yellow]note[/]: no {where} {name} yet; building it first")
            callback = display.start(name, where, expected.seconds.get(name), request.progress)
            started = time.perf_counter()
            results[name] = stage.run(replace(request, progress=callback))
            display.finish(name)
            elapsed = time.perf_counter() - started
            if seconds is not None:
                seconds[name] = elapsed
            if results[name].computed:
                stage_times.record(workspace, family, name, elapsed)
    return results


def ensure_built(
    names: str | Sequence[str],
    config: LanguageConfig,
    workspace: Workspace,
    *,
    family: str,
    console: Console | None = None,
) -> None:
    """Build the family stages ``names`` (and what they read) whose outputs are missing, in one build.

    An output already in place is used as it is, whatever options made it.
    """
    wanted = (names,) if isinstance(names, str) else tuple(names)
    missing = [name for name in wanted if not _BY_NAME[name].output(Request(config, family, None, workspace)).exists()]
    if missing:
        build(missing, config, workspace, family=family, console=console)


def load_cost_model(
    workspace: Workspace, env_id: str, variant: str = "full", *, with_costs: bool = True, console: Console | None = None
) -> CostModel:
    """The cost model of ``env_id``'s ``variant``, building what is missing first (with a note).

    Artifacts already in place are used as they are, whatever options built them (a user who
    ran ``smallctl precompute --llm hf:…`` keeps that table); a missing one is built with the
    default settings and the variant's ablation flags. ``with_costs=False`` needs only the
    embeddings (E_l), so an algorithm that never reads ĉ does not wait for the verifier. A
    corrupt or outdated artifact raises ArtifactError naming the file and the command that
    rebuilds it.
    """
    config = LanguageConfig(**parse_variant(variant), constraint_set=variant_set(variant))
    target = "cost_table" if with_costs else "embeddings"
    output = _BY_NAME[target].output(Request(config, env_spec(env_id).family, env_id, workspace))
    if not output.is_file():
        console = console or Console(stderr=True)
        missing = "cost table is missing; building it" if with_costs else "embeddings are missing; building them"
        console.print(f"[yellow]note[/]: the {env_id}/{variant} {missing} first")
        build(target, config, workspace, env_id=env_id, console=console)
    return read_cost_model(workspace, env_id, variant, with_costs=with_costs)
