"""One sweep run in its own process: ``python -m smallctl.lab.sweep.worker TASK.json``.

Both executors start this module as a subprocess, so a run that crashes (an exception, a
segfault, the OOM killer) takes only itself down. The worker reads its :class:`WorkerTask`,
calls the task's *target* (by default :func:`train_run`: start the run, or resume it from its
newest checkpoint), and keeps ``progress/<key>.json`` up to date for the sweep's table.

Exit codes: 0 the run is complete; 130 it stopped on SIGINT/SIGTERM after writing a
checkpoint; 2 a user error (bad option, missing artifact); 1 an internal error. The last
line of the worker's stderr names the error (``error: ...``): the sweep reports it as the
run's failure reason.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import shutil
import signal
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

from rich.console import Console

from smallctl.core.atomic import atomic_path
from smallctl.core.errors import ConfigError, UserError
from smallctl.core.workspace import Workspace
from smallctl.lab.report.runs import total_cost
from smallctl.lab.sweep.state import checkpoint_iteration
from smallctl.rl.algos.config import TrainConfig
from smallctl.runs.train import resume_training, start_training

EXIT_COMPLETE = 0
EXIT_INTERNAL = 1
EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130

DEFAULT_TARGET = "smallctl.lab.sweep.worker:train_run"
PROGRESS_INTERVAL = 1.0
"""Seconds between rewrites of the progress file."""


@dataclass(frozen=True)
class WorkerTask:
    """What one worker is asked to do (written as ``tasks/<key>.json``).

    Attributes:
        key: The run's key.
        workspace: The workspace root (absolute), for the cost tables.
        run_dir: The run folder to create, or to resume from.
        train: The run's resolved TrainConfig, as a dict.
        progress: The progress file to keep up to date.
        target: ``module:function`` that trains the run (see :class:`Target`).
    """

    key: str
    workspace: str
    run_dir: str
    train: dict[str, Any]
    progress: str
    target: str = DEFAULT_TARGET

    def write(self, path: Path) -> None:
        """Write the task as JSON, atomically."""
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(asdict(self), indent=2, sort_keys=True) + "\n", encoding="utf-8")

    @classmethod
    def read(cls, path: Path) -> WorkerTask:
        """The task in ``path``."""
        return cls(**json.loads(Path(path).read_text(encoding="utf-8")))


@dataclass(frozen=True)
class WorkerOutcome:
    """How a target's call ended.

    Attributes:
        env_steps: Env steps the run has done in total.
        interrupted: Whether it stopped early on request (a checkpoint was written).
        resumed: Whether it continued from a checkpoint rather than starting afresh.
        evaluation: Means of its last evaluation's episodes (with ``cost``, the total
            ground-truth cost), or None.
    """

    env_steps: int
    interrupted: bool
    resumed: bool
    evaluation: dict[str, float] | None


class Target(Protocol):
    """What a worker calls: train ``task``'s run, calling ``on_progress`` with every iteration's
    metrics (at least ``env_steps``) and stopping with a checkpoint once ``should_stop()``."""

    def __call__(
        self, task: WorkerTask, *, on_progress: Callable[[dict[str, Any]], None], should_stop: Callable[[], bool]
    ) -> WorkerOutcome: ...


def train_run(
    task: WorkerTask, *, on_progress: Callable[[dict[str, Any]], None], should_stop: Callable[[], bool]
) -> WorkerOutcome:
    """Train ``task``'s run with the real trainer: resume it from its newest checkpoint if it has
    one, else start it in ``task.run_dir`` (a folder left without any checkpoint by an attempt
    that died early holds nothing to resume and is replaced)."""

    config = TrainConfig.from_dict(task.train)
    workspace = Workspace(Path(task.workspace))
    run_dir = Path(task.run_dir)
    console = Console(stderr=True, highlight=False, soft_wrap=True)
    resumed = checkpoint_iteration(run_dir) is not None
    if resumed:
        console.print(f"resuming {run_dir} from its checkpoint at iteration {checkpoint_iteration(run_dir)}")
        result = resume_training(
            run_dir, workspace, steps=config.steps, should_stop=should_stop, on_iteration=on_progress, console=console
        )
    else:
        if run_dir.exists():
            console.print(f"{run_dir} has no checkpoint to resume from: starting it again")
            shutil.rmtree(run_dir)
        console.print(f"starting {run_dir}")
        result = start_training(
            config, workspace, run_dir=run_dir, should_stop=should_stop, on_iteration=on_progress, console=console
        )
    console.print(
        f"{'stopped' if result.interrupted else 'finished'} at {result.env_steps:,} env steps ({result.iterations} "
        "iterations)"
    )
    evaluation = (
        None if result.evaluation is None else {**result.evaluation, "cost": float(total_cost(result.evaluation))}
    )
    return WorkerOutcome(
        env_steps=result.env_steps, interrupted=result.interrupted, resumed=resumed, evaluation=evaluation
    )


def load_target(spec: str) -> Target:
    """The function named by ``module:function``."""
    module, _, name = spec.partition(":")
    if not module or not name:
        raise ConfigError(
            f"worker target {spec!r} is not of the form module:function", "e.g. smallctl.lab.sweep.worker:train_run"
        )
    return getattr(importlib.import_module(module), name)


def _finite(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else None


class ProgressWriter:
    """Keeps ``task.progress`` current: state, env steps, and the latest reward and cost."""

    def __init__(self, task: WorkerTask) -> None:
        self.path = Path(task.progress)
        config = TrainConfig.from_dict(task.train)
        self.values: dict[str, Any] = {
            "key": task.key,
            "state": "running",
            "env_steps": 0,
            "total": config.iterations * config.batch_steps,
            "reward": None,
            "cost": None,
            "steps_per_second": None,
            "final": None,
        }
        self.last_write = 0.0

    def write(self) -> None:
        """Rewrite the file now."""
        self.values["updated"] = time.time()
        with atomic_path(self.path) as tmp:
            tmp.write_text(json.dumps(self.values), encoding="utf-8")
        self.last_write = time.monotonic()

    def update(self, row: dict[str, Any]) -> None:
        """Take one iteration's metrics row; rewrite the file at most every :data:`PROGRESS_INTERVAL` s."""
        self.values["env_steps"] = int(row["env_steps"])
        reward = _finite(row.get("reward"))
        if reward is not None:
            self.values["reward"] = reward
            self.values["cost"] = _finite(total_cost(row))
        self.values["steps_per_second"] = _finite(row.get("steps_per_second"))
        if time.monotonic() - self.last_write >= PROGRESS_INTERVAL:
            self.write()

    def finish(self, outcome: WorkerOutcome) -> None:
        """Record how the run ended."""
        self.values.update(
            state="interrupted" if outcome.interrupted else "complete",
            env_steps=outcome.env_steps,
            resumed=outcome.resumed,
            final=outcome.evaluation,
        )
        self.write()


PARENT_VARIABLE = "SMALLCTL_SWEEP_PARENT"
"""The pid of the process that spawned the worker (set by :func:`smallctl.lab.sweep.executors.spawn_worker`)."""


def stop_with_parent() -> None:
    """Have the kernel send this process SIGTERM when its parent dies (Linux), so a worker whose
    sweep (or Ray worker) was killed checkpoints and exits instead of training on, orphaned,
    into a folder the next sweep will use."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    PR_SET_PDEATHSIG = 1
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    expected = os.environ.get(PARENT_VARIABLE)
    if expected is not None and os.getppid() != int(expected):  # it died before prctl took effect
        os.kill(os.getpid(), signal.SIGTERM)


class StopFlag:
    """Set by SIGINT or SIGTERM: the target stops after its current iteration, with a checkpoint."""

    def __init__(self) -> None:
        self.requested = False
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._handle)

    def _handle(self, signum: int, frame: Any) -> None:
        self.requested = True

    def __call__(self) -> bool:
        return self.requested


def main(argv: list[str] | None = None) -> int:
    """Run the task file given as the only argument; return the exit code (see the module docstring)."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m smallctl.lab.sweep.worker TASK.json", file=sys.stderr)
        return EXIT_USER_ERROR
    stop = StopFlag()
    stop_with_parent()
    try:
        task = WorkerTask.read(Path(args[0]))
        progress = ProgressWriter(task)
        progress.write()
        outcome = load_target(task.target)(task, on_progress=progress.update, should_stop=stop)
    except UserError as error:
        print(f"error: {error}", file=sys.stderr, flush=True)
        return EXIT_USER_ERROR
    except Exception as error:  # a bug or a broken environment: keep the traceback in the log
        traceback.print_exc()
        print(f"error: internal error: {error.__class__.__name__}: {error}", file=sys.stderr, flush=True)
        return EXIT_INTERNAL
    progress.finish(outcome)
    return EXIT_INTERRUPTED if outcome.interrupted else EXIT_COMPLETE


if __name__ == "__main__":
    sys.exit(main())
