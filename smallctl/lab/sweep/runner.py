"""The ``sweep`` stage: run every run of a sweep spec that is not complete yet, and record them.

:func:`run_sweep` plans the spec's runs (:mod:`smallctl.lab.sweep.plan`), sets aside every
run folder that is *stale* (see :func:`staleness`: trained on another cost table or by other
training code), copies in every run it then lacks that another sweep of the workspace has
complete and fresh (:func:`adopt_runs`: a run's key is a digest of its whole config, so the
same key is the same run), so that only the stale runs without such a copy start afresh,
reconciles the sweep's state with its run folders, builds the cost table of every (env,
variant) the remaining runs use (once, here, before any worker starts, so parallel workers
never build the same table), then
schedules the runs on the executor (:mod:`smallctl.lab.sweep.scheduler`). Its summary is
``workspace/sweeps/<name>/sweep.json`` and ``sweep.parquet``.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console

from smallctl.core.hashing import training_code_fingerprint
from smallctl.core.workspace import Workspace
from smallctl.lab.report.runs import final_evaluation, read_rows
from smallctl.lab.sweep.executors import Executor
from smallctl.lab.sweep.plan import PlannedRun, plan_runs
from smallctl.lab.sweep.scheduler import Scheduler, Snapshot
from smallctl.lab.sweep.spec import SweepSpec
from smallctl.lab.sweep.state import COMPLETE, FAILED, SweepFolder, SweepState, is_complete
from smallctl.lab.sweep.worker import DEFAULT_TARGET
from smallctl.language.pipeline import load_cost_model
from smallctl.rl.algos.config import algo_spec
from smallctl.rl.train.run import RunFolder
from smallctl.rl.train.trainer import cost_model_digest
from smallctl.runs.cost_model import resolve_cost_model


@dataclass(frozen=True)
class SweepResult:
    """How a sweep invocation ended.

    Attributes:
        folder: The sweep folder.
        counts: Runs per status.
        failures: ``(run key, reason)`` of every failed run.
        stopped: Whether it stopped on request before every run was done.
    """

    folder: Path
    counts: dict[str, int]
    failures: list[tuple[str, str]]
    stopped: bool


def prepare_cost_tables(runs: Sequence[PlannedRun], workspace: Workspace, console: Console | None) -> None:
    """Build (or check) the cost table of every (env, variant) ``runs`` use, one after another."""

    needs: dict[tuple[str, str], bool] = {}
    for r in runs:
        if ":" not in r.env:
            needs[(r.env, r.variant)] = needs.get((r.env, r.variant), False) or algo_spec(r.algo).reads_cost_table
    for (env, variant), with_costs in needs.items():
        load_cost_model(workspace, env, variant, with_costs=with_costs, console=console)


StaleJudge = Callable[[PlannedRun, Path], "str | None"]
"""Says why a run folder of a planned run is stale, or None when it is fresh."""


def staleness(workspace: Workspace, console: Console | None) -> StaleJudge:
    """A judge of run folders: why a run folder was trained on another cost table or by other
    code than a run of its config started now would be, or None.

    A run folder records the digest of the cost table it trained on and the fingerprint of the
    training code (:func:`~smallctl.core.hashing.training_code_fingerprint`); it is stale when either
    differs from what a run started now would record, or when it recorded none (a run of an
    older smallctl). A folder without a ``config.json`` has nothing to judge. The cost tables
    of the judged runs are built first if missing, each digest once.
    """

    code = training_code_fingerprint()
    digests: dict[tuple[str, str, str], str] = {}

    def judge(run: PlannedRun, run_dir: Path) -> str | None:
        if not (run_dir / "config.json").is_file():
            return None
        saved = RunFolder.open(run_dir).read_config()
        table = (run.config.env, run.config.cost_variant, run.config.spec.cost)
        if table not in digests:
            digests[table] = cost_model_digest(resolve_cost_model(run.config, workspace, console))
        if saved.get("cost_model", {}).get("digest") != digests[table]:
            return f"its {run.config.env}/{run.config.cost_variant} cost table changed since it was trained"
        if saved.get("code") != code:
            return (
                "the training code changed since it was trained"
                if "code" in saved
                else "it recorded no training-code fingerprint (an older smallctl)"
            )
        return None

    return judge


def stale_runs(runs: Sequence[PlannedRun], folder: SweepFolder, judge: StaleJudge) -> dict[str, str]:
    """Run key → why, for every run of ``folder`` that ``judge`` finds stale."""
    reasons = {run.key: judge(run, folder.run_dir(run.key)) for run in runs}
    return {key: why for key, why in reasons.items() if why is not None}


def adopt_runs(runs: Sequence[PlannedRun], folder: SweepFolder, judge: StaleJudge) -> dict[str, str]:
    """Copy into ``folder`` every run of ``runs`` it has no folder for and another sweep beside
    it has complete and fresh (``judge`` finds it not stale); return run key → the sweep it
    came from.

    Each copy is made under a temporary name and renamed into place, so an interrupted copy
    never looks like a run.
    """
    others = (
        sorted(p for p in folder.path.parent.iterdir() if p.is_dir() and p != folder.path)
        if folder.path.parent.is_dir()
        else []
    )
    adopted: dict[str, str] = {}
    for run in runs:
        target = folder.run_dir(run.key)
        if target.exists():
            continue
        candidates = (p / "runs" / run.key for p in others)
        source = next((c for c in candidates if is_complete(run, c) and judge(run, c) is None), None)
        if source is None:
            continue
        partial = target.with_name(f"{target.name}.copying")
        shutil.rmtree(partial, ignore_errors=True)
        shutil.copytree(source, partial)
        partial.rename(target)
        adopted[run.key] = source.parent.parent.name
    return adopted


def set_aside(run_dir: Path) -> Path:
    """Rename a stale run folder to ``<name>.stale-<n>`` (the first free n) beside it; return the new path."""
    n = 1
    while (target := run_dir.with_name(f"{run_dir.name}.stale-{n}")).exists():
        n += 1
    run_dir.rename(target)
    return target


def sweep_state(spec: SweepSpec, workspace: Workspace) -> tuple[list[PlannedRun], SweepState, SweepFolder]:
    """The spec's runs and their state as the run folders show it now, without running or writing anything."""
    runs = plan_runs(spec)
    folder = SweepFolder.of(workspace, spec.name)
    state = SweepState.load(folder)
    state.reconcile(folder, runs)
    return runs, state, folder


def run_sweep(
    spec: SweepSpec,
    workspace: Workspace,
    executor: Executor,
    *,
    launch: Mapping[str, Any] | None = None,
    retries: int = 0,
    should_stop: Callable[[], bool] = lambda: False,
    on_update: Callable[[Snapshot], None] = lambda snapshot: None,
    on_event: Callable[[str], None] = lambda message: None,
    console: Console | None = None,
    target: str = DEFAULT_TARGET,
    prepare: Callable[[Sequence[PlannedRun], Workspace, Console | None], None] = prepare_cost_tables,
    judge: Callable[[Workspace, Console | None], StaleJudge] = staleness,
) -> SweepResult:
    """Run every incomplete or stale run of ``spec`` on ``executor`` (see the module docstring).

    ``launch`` (e.g. the command line and git commit) is recorded in ``sweep.json``;
    ``target`` is the ``module:function`` workers train with, ``prepare`` builds what the
    runs need first and ``judge`` makes the judge of which run folders are stale (all
    replaceable for tests).
    """
    workspace = workspace.ensure()
    runs = plan_runs(spec)
    folder = SweepFolder.of(workspace, spec.name).ensure()
    with folder.lock():
        state = SweepState.load(folder)
        is_stale = judge(workspace, console)
        # Stale folders go aside first, so that a fresh copy in another sweep can take their place.
        stale = stale_runs(runs, folder, is_stale)
        moved = {key: set_aside(folder.run_dir(key)) for key in stale}
        for key in stale:
            state.records.pop(key, None)  # its numbers were of the old run
        adopted = adopt_runs(runs, folder, is_stale)
        for key, source in adopted.items():
            on_event(f"[green]reused[/] {key}: complete in sweep {source} (the same config, hence the same key)")
        for key, why in stale.items():
            action = "replaced" if key in adopted else "rerun"
            on_event(f"[yellow]{action}[/] {key}: {why} (its old folder is now {moved[key].name})")
        state.reconcile(folder, runs)
        started = time.monotonic()
        todo = [r for r in runs if state.records[r.key].status != COMPLETE]
        fresh = bool(todo or adopted or not state.launch)
        if fresh:  # an invocation that finds everything done keeps the launch (command, commit, time) that did it
            planned = {run.key for run in runs}
            copied_before = {  # runs an earlier invocation copied in stay copied in, unless set aside since
                key: source
                for key, source in state.launch.get("reused", {}).items()
                if key in planned and key not in stale
            }
            state.launch = {
                "spec": spec.as_dict(),
                **dict(launch or {}),
                "executor": executor.description,
                "workspace": str(workspace.root.resolve()),
                "started": time.strftime("%Y-%m-%d %H:%M:%S"),
                "reused": {**copied_before, **adopted},
            }
        state.save(folder, runs)
        if todo:
            prepare(todo, workspace, console)
        stop_requested = False

        def stop() -> bool:
            nonlocal stop_requested
            stop_requested = stop_requested or should_stop()
            return stop_requested

        Scheduler(
            runs=runs,
            state=state,
            folder=folder,
            executor=executor,
            workspace=workspace.root,
            retries=retries,
            target=target,
            on_update=on_update,
            on_event=on_event,
        ).run(stop)
        for run in runs:  # a complete run whose record lost its numbers (e.g. sweep.json was deleted)
            record = state.records[run.key]
            if record.status == COMPLETE and record.final is None:
                record.final, _ = final_evaluation(read_rows(folder.run_dir(run.key) / "eval.parquet"))
        if fresh:
            state.launch["seconds"] = round(
                time.monotonic() - started, 1
            )  # this invocation's, cost tables built included
        state.save(folder, runs)
    failures = [(key, r.error or "") for key, r in state.records.items() if r.status == FAILED]
    return SweepResult(folder=folder.path, counts=state.counts(), failures=failures, stopped=stop_requested)
