"""``smallctl sweep``: run a grid of training runs from an experiment file (or options), with a live table.

Examples::

    smallctl sweep experiments/grid.toml --budget quick --workers 2
    smallctl sweep experiments/goal.toml --budget full --ray --ray-address ray://head:10001
    smallctl sweep --name mine --env grid-onepath --algo mappo --algo small-mappo --seed 0 --seed 1 --steps 2e5

Rerunning the same command skips complete runs and resumes interrupted and failed ones from
their checkpoints. Ctrl-C stops every running run with a checkpoint; a second Ctrl-C ends
them at once.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.live import Live
from rich.table import Table

from smallctl.app.commands.train import StopOnInterrupt, parse_count
from smallctl.core.errors import ConfigError
from smallctl.lab.report.provenance import command_line, git_commit
from smallctl.lab.sweep.display import render
from smallctl.lab.sweep.executors import Executor, LocalExecutor, RayExecutor
from smallctl.lab.sweep.plan import PlannedRun
from smallctl.lab.sweep.runner import run_sweep, sweep_state
from smallctl.lab.sweep.spec import SweepSpec, for_constraint_set, load_spec, spec_from_options
from smallctl.lab.sweep.state import SweepState

_GRID_OPTIONS = ("env", "algo", "seed", "variant", "n_agents", "steps", "train")


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs, each VALUE read as a TOML value (``3e-4``, ``true``, ``"text"``);
    a bare word is a string."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--train {item!r} is not KEY=VALUE", "e.g. --train actor_lr=3e-4")
        try:
            out[key.strip()] = tomllib.loads(f"value = {text.strip()}")["value"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = text.strip()
    return out


def _spec(
    ctx: typer.Context, spec_file: Path | None, budget: str, name: str | None, options: dict[str, Any]
) -> SweepSpec:
    given = [o for o in _GRID_OPTIONS if ctx.get_parameter_source(o).name == "COMMANDLINE"]
    if spec_file is not None:
        if given:
            raise ConfigError(
                f"--{given[0].replace('_', '-')} cannot be combined with a spec file",
                "put it in the file's grid, train or budget table, or drop the file",
            )
        return load_spec(spec_file, budget, name=name)
    if ctx.get_parameter_source("budget").name == "COMMANDLINE":
        raise ConfigError(
            "--budget chooses a table of a spec file, and no spec file was given",
            "pass one, e.g. experiments/grid.toml",
        )
    if name is None or not options["env"] or not options["algo"] or options["steps"] is None:
        raise ConfigError(
            "a sweep needs a spec file, or --name, --env, --algo and --steps",
            "e.g. smallctl sweep experiments/grid.toml, or smallctl sweep --name mine --env grid-onepath --algo "
            "mappo --steps 2e5",
        )
    return spec_from_options(
        name=name,
        envs=options["env"],
        algos=options["algo"],
        seeds=options["seed"] or [0],
        steps=options["steps"],
        variants=options["variant"] or ["full"],
        n_agents=options["n_agents"] or [2],
        train=parse_overrides(options["train"] or []),
    )


def _status_table(runs: Sequence[PlannedRun], state: SweepState) -> Table:
    steps = sum(run.config.iterations * run.config.batch_steps for run in runs)
    table = Table(title=f"{len(runs)} runs, {steps:,} env steps")
    for column in ("run", "status", "attempts", "env steps", "reason"):
        table.add_column(column, overflow="fold")
    for run in runs:
        record = state.records[run.key]
        table.add_row(run.key, record.status, str(record.attempts), f"{record.env_steps:,}", record.error or "")
    return table


def _executor(workers: int, ray: bool, ray_address: str | None, cpus_per_run: int) -> Executor:
    if ray or ray_address:
        return RayExecutor(ray_address, num_cpus=workers * cpus_per_run, cpus_per_run=cpus_per_run)
    return LocalExecutor(workers)


def sweep(
    ctx: typer.Context,
    spec_file: Annotated[
        Path | None,
        typer.Argument(
            metavar="[SPEC]",
            help="Experiment file, e.g. experiments/grid.toml (or give the grid with --env/--algo/--steps).",
        ),
    ] = None,
    budget: Annotated[str, typer.Option("--budget", help="Budget table of the spec file: quick or full.")] = "quick",
    name: Annotated[
        str | None,
        typer.Option(
            "--name", help="Sweep name: its folder is <workspace>/sweeps/<name> (default: <file stem>-<budget>)."
        ),
    ] = None,
    env: Annotated[list[str] | None, typer.Option("--env", help="Without a spec file: an env id (repeatable).")] = None,
    algo: Annotated[
        list[str] | None, typer.Option("--algo", help="Without a spec file: an algorithm (repeatable).")
    ] = None,
    seed: Annotated[
        list[int] | None, typer.Option("--seed", help="Without a spec file: a seed (repeatable; default 0).")
    ] = None,
    variant: Annotated[
        list[str] | None,
        typer.Option("--variant", help="Without a spec file: a cost-table variant (repeatable; default full)."),
    ] = None,
    n_agents: Annotated[
        list[int] | None,
        typer.Option("--n-agents", help="Without a spec file: an agent count (repeatable; default 2)."),
    ] = None,
    steps: Annotated[
        int | None,
        typer.Option("--steps", parser=parse_count, metavar="INTEGER", help="Without a spec file: env steps per run."),
    ] = None,
    train: Annotated[
        list[str] | None,
        typer.Option(
            "--train",
            metavar="KEY=VALUE",
            help="Without a spec file: a training option for every run, e.g. num_envs=32 (repeatable).",
        ),
    ] = None,
    workers: Annotated[
        int, typer.Option("--workers", help="Runs at once (local processes, or the size of a local Ray instance).")
    ] = os.cpu_count() or 1,
    ray: Annotated[
        bool,
        typer.Option(
            "--ray",
            help="Run each run as a Ray task on a local Ray instance started for the sweep (needs: pip install "
            "'smallctl\\[ray]').",
        ),
    ] = False,
    ray_address: Annotated[
        str | None,
        typer.Option(
            "--ray-address",
            envvar="SMALLCTL_RAY_ADDRESS",
            metavar="ADDRESS",
            help="Run on the existing Ray cluster at ADDRESS (implies --ray); it must see this workspace at the same "
            "path.",
        ),
    ] = None,
    retries: Annotated[
        int,
        typer.Option(
            "--retries", help="Extra attempts a failed run gets in this invocation (it resumes from its checkpoint)."
        ),
    ] = 0,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="List the runs and their status; run nothing.")] = False,
    constraint_set: Annotated[
        str | None,
        typer.Option(
            "--constraint-set",
            metavar="NAME",
            help="Train every run on your named constraint set (scored with 'smallctl precompute --constraints FILE "
            "--name NAME'); the sweep folder gets the set's name unless --name is given.",
        ),
    ] = None,
) -> None:
    """Run a grid of training runs: skips complete runs, resumes interrupted ones, reports failures."""
    app = ctx.obj
    console = app.console
    options = {
        "env": env,
        "algo": algo,
        "seed": seed,
        "variant": variant,
        "n_agents": n_agents,
        "steps": steps,
        "train": train,
    }
    spec = _spec(ctx, spec_file, budget, name, options)
    if constraint_set is not None:
        spec = for_constraint_set(spec, constraint_set, rename=name is None)
    if retries < 0:
        raise ConfigError(f"--retries must be 0 or more, not {retries}", "pass --retries 0 or more")
    runs, state, folder = sweep_state(spec, app.workspace)
    if dry_run:
        console.print(_status_table(runs, state))
        console.print(f"sweep folder: {folder.path}", highlight=False, soft_wrap=True)
        return
    executor = _executor(workers, ray, ray_address, max(run.config.torch_threads for run in runs))
    title = f"sweep {spec.name} ({len(runs)} runs, {executor.description})"
    stop = StopOnInterrupt()
    try:
        with stop, Live(console=console, refresh_per_second=2, transient=False) as live:
            result = run_sweep(
                spec,
                app.workspace,
                executor,
                launch={"command": command_line(ctx), "commit": git_commit()},
                retries=retries,
                should_stop=stop,
                on_update=lambda snapshot: live.update(render(snapshot, title)),
                on_event=lambda message: live.console.print(message, highlight=False),
                console=live.console,
            )
    finally:
        executor.close()
    counts = ", ".join(f"{n} {status}" for status, n in result.counts.items() if n)
    console.print(
        f"sweep {spec.name}: {counts}; summary in {result.folder / 'sweep.json'}", highlight=False, soft_wrap=True
    )
    if result.failures:
        failed = Table(title="failed runs (rerun the same command to retry them; they resume from their checkpoints)")
        failed.add_column("run")
        failed.add_column("reason")
        for key, reason in result.failures:
            failed.add_row(key, reason)
        console.print(failed)
    if result.stopped:
        console.print("stopped: rerun the same command to continue", highlight=False)
        raise typer.Exit(130)
    if result.failures:
        raise typer.Exit(1)
    console.print(f"report: smallctl report {result.folder}", highlight=False, soft_wrap=True)
