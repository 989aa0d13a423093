"""``smallctl train``: train one of the six algorithms, with a live progress bar; ``--resume RUN`` continues a run.

Every field of :class:`~smallctl.rl.algos.config.TrainConfig` is an option of this command,
built from the field's type, default and help text, so the CLI and the dataclass cannot
disagree: ``--actor-lr 9e-05``, ``--value-norm/--no-value-norm``, ``--steps 2e6`` ...
``--preset NAME`` starts from one of :data:`~smallctl.rl.algos.config.PRESETS` instead of the
defaults (``--preset paper``: the paper's hyperparameters); options given explicitly win.
``--constraint-set NAME`` trains on a user's named constraint set
(:mod:`smallctl.language.stages.named_sets`) instead of the shipped one: the variant ``full@NAME``. The
cost model is built (when missing) before training starts, so its progress shows first.
"""

from __future__ import annotations

import functools
import inspect
import json
import math
import signal
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from smallctl.core.config import flag, help_of, typer_parameters
from smallctl.core.errors import ConfigError
from smallctl.language.config import with_set
from smallctl.rl.algos.config import PRESETS, TrainConfig, preset_values
from smallctl.rl.applicable import HEADERS, episode_metrics
from smallctl.rl.train.run import RunFolder
from smallctl.runs.cost_model import resolve_cost_model
from smallctl.runs.train import TrainResult, planned_steps, resume_training, start_training


def parse_count(value: Any) -> int:
    """A whole number that may be written like a float: ``2e6``, ``1000``, ``1_000``."""
    if isinstance(value, int):
        return value
    try:
        number = float(str(value).replace("_", ""))
    except ValueError:
        raise typer.BadParameter(f"{value!r} is not a number") from None
    if not number.is_integer():
        raise typer.BadParameter(f"{value!r} is not a whole number")
    return int(number)


def config_parameters() -> list[inspect.Parameter]:
    """One keyword parameter per TrainConfig field, annotated with its typer option
    (``--env-kwargs`` as a JSON string; counts may be written ``2e6``)."""
    env_kwargs = Annotated[str, typer.Option("--env-kwargs", help=help_of(TrainConfig, "env_kwargs"))]
    return typer_parameters(TrainConfig, options={"env_kwargs": (env_kwargs, "{}")}, parsers={int: parse_count})


def config_from_options(
    options: dict[str, Any], *, preset: str = "default", given: frozenset[str] | None = None
) -> TrainConfig:
    """The TrainConfig of the parsed options (``--env-kwargs`` is parsed as JSON): preset
    ``preset``'s values for the options not ``given`` explicitly (all count as given if None).
    A ``constraint_set`` option (``--constraint-set NAME``) selects that set in the cost variant
    (``full`` → ``full@NAME``)."""
    values = dict(options)
    constraint_set = values.pop("constraint_set", None)
    given = frozenset(values) if given is None else given
    values.update({name: value for name, value in preset_values(preset).items() if name not in given})
    try:
        values["env_kwargs"] = json.loads(values["env_kwargs"])
    except json.JSONDecodeError as error:
        raise ConfigError(
            f"--env-kwargs is not valid JSON ({error.msg})",
            "pass a JSON object, e.g. --env-kwargs '{\"max_cycles\": 25}'",
        ) from None
    if not isinstance(values["env_kwargs"], dict):
        raise ConfigError("--env-kwargs must be a JSON object", "e.g. --env-kwargs '{\"max_cycles\": 25}'")
    config = TrainConfig(**values)
    return (
        replace(config, cost_variant=with_set(config.cost_variant, constraint_set))
        if constraint_set is not None
        else config
    )


class StopOnInterrupt:
    """While active, the first Ctrl-C asks training to stop after the current iteration
    (which then writes a checkpoint); a second one aborts at once."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None

    def __call__(self) -> bool:
        return self.requested

    def _handle(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> StopOnInterrupt:
        self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        signal.signal(signal.SIGINT, self._previous)


def _given(ctx: typer.Context, name: str) -> bool:
    """Whether option ``name`` was given on the command line or through an environment variable."""
    source = ctx.get_parameter_source(name)
    return source is not None and source.name in ("COMMANDLINE", "ENVIRONMENT")


def _progress_fields(row: dict[str, Any], shown: dict[str, str]) -> dict[str, str]:
    """The progress bar's live fields: steps/s, and the latest finished episodes' reward and cost."""
    shown = dict(shown, sps=f"{row['steps_per_second']:,.0f}")
    if not math.isnan(row["reward"]):
        shown.update(reward=f"{row['reward']:.2f}", cost=f"{row['cost']:.1f}")
    return shown


def _value(values: dict[str, Any], key: str) -> str:
    value = values[key]
    return "-" if isinstance(value, float) and math.isnan(value) else f"{value:.3f}"


def _summary(result: TrainResult) -> Table:
    """The last iteration's training episodes and the last evaluation, side by side, in the
    columns that apply to the run (:func:`~smallctl.rl.applicable.episode_metrics`); "-" where the
    last iteration ended no episode."""
    table = Table(title=f"{result.run.name}: {result.iterations} iterations, {result.env_steps:,} env steps")
    columns = episode_metrics(result.config.env, result.config.algo)
    table.add_column("")
    for key in columns:
        table.add_column(HEADERS[key], justify="right")
    for label, values in (("last training episodes", result.last), ("last evaluation (eval split)", result.evaluation)):
        if values is not None:
            table.add_row(label, *(_value(values, key) for key in columns))
    return table


def train(ctx: typer.Context, resume: Path | None = None, preset: str = "default", **options: Any) -> None:
    """Train a MAPPO/HAPPO-family agent team on an env with language constraints (see --algo)."""
    state = ctx.obj
    workspace = state.workspace.ensure()
    stop = StopOnInterrupt()
    shown = {"sps": "-", "reward": "-", "cost": "-"}
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:,.0f}/{task.total:,.0f} steps"),
        TextColumn("{task.fields[sps]} steps/s"),
        TextColumn("reward {task.fields[reward]}"),
        TextColumn("cost {task.fields[cost]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=state.console,
        transient=True,
    )

    def on_iteration(row: dict[str, Any]) -> None:
        nonlocal shown
        shown = _progress_fields(row, shown)
        progress.update(task, completed=row["env_steps"], **shown)

    if resume is not None:
        given = [name for name in ("preset", *options) if name != "steps" and _given(ctx, name)]
        if given:
            raise ConfigError(
                f"{flag(given[0])} cannot change a resumed run", "drop it; only --steps may be given with --resume"
            )
        steps = options["steps"] if _given(ctx, "steps") else None
        description, total = f"resuming {Path(resume).name}", planned_steps(resume, steps)
        cost_model = resolve_cost_model(
            TrainConfig.from_dict(RunFolder.open(resume).read_config()["train"]), workspace, state.console
        )
        run = functools.partial(resume_training, resume, workspace, steps=steps, cost_model=cost_model)
    else:
        config = config_from_options(
            options, preset=preset, given=frozenset(name for name in options if _given(ctx, name))
        )
        description, total = f"{config.algo} on {config.env}", config.iterations * config.batch_steps
        cost_model = resolve_cost_model(config, workspace, state.console)
        run = functools.partial(start_training, config, workspace, cost_model=cost_model)
    with stop, progress:
        task = progress.add_task(description, total=total, **shown)
        result = run(should_stop=stop, on_iteration=on_iteration, console=state.console)
    if result.interrupted:
        state.console.print(
            f"interrupted: checkpoint {result.checkpoint} written; continue with: smallctl train --resume {result.run}",
            highlight=False,
            soft_wrap=True,
        )
        raise typer.Exit(130)
    state.console.print(_summary(result))
    state.console.print(f"run folder: {result.run}", highlight=False, soft_wrap=True)


train.__signature__ = inspect.Signature(
    [
        inspect.Parameter("ctx", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=typer.Context),
        inspect.Parameter(
            "resume",
            inspect.Parameter.KEYWORD_ONLY,
            default=None,
            annotation=Annotated[
                Path | None,
                typer.Option(
                    "--resume",
                    help="Continue this run folder exactly from its newest checkpoint (only --steps may be given with "
                    "it).",
                ),
            ],
        ),
        inspect.Parameter(
            "preset",
            inspect.Parameter.KEYWORD_ONLY,
            default="default",
            annotation=Annotated[
                str,
                typer.Option(
                    "--preset",
                    help=f"Start from these defaults instead: {', '.join(PRESETS)} (paper: the SMALL paper's "
                    "hyperparameters); options given explicitly win.",
                ),
            ],
        ),
        inspect.Parameter(
            "constraint_set",
            inspect.Parameter.KEYWORD_ONLY,
            default=None,
            annotation=Annotated[
                str | None,
                typer.Option(
                    "--constraint-set",
                    metavar="NAME",
                    help="Train on your named constraint set (scored with 'smallctl precompute --constraints FILE "
                    "--name NAME') instead of the shipped one: the cost variant's @NAME.",
                ),
            ],
        ),
        *config_parameters(),
    ]
)
