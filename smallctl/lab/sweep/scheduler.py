"""The sweep loop: keep the executor full, record how every attempt ends, retry, stop cleanly.

Runs that are not complete are queued in plan order. Each attempt gets a task file, and its
record turns ``running``; when it ends, the worker's exit code, its progress file and its
run folder decide the record's new status:

- exit 0 and the final checkpoint on disk: ``complete``;
- exit 130, or a stop the sweep asked for: ``interrupted`` (it resumes next time);
- anything else: ``failed``, with the reason: the worker's last ``error:`` line, the signal
  that killed it, or what the executor knows. A failed run is queued again up to
  ``retries`` times in this invocation, and is always retried by the next one; either way it
  resumes from its newest checkpoint.

``sweep.json`` is rewritten after every change. The first ``should_stop()`` asks every
running worker to checkpoint and exit, and starts no new run; an exception (a second Ctrl-C)
ends the workers at once, and their runs are recorded as interrupted.
"""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from smallctl.lab.sweep.executors import Ended, Executor, Launch
from smallctl.lab.sweep.plan import PlannedRun
from smallctl.lab.sweep.state import (
    COMPLETE,
    FAILED,
    INTERRUPTED,
    RUNNING,
    SweepFolder,
    SweepState,
    checkpoint_iteration,
    is_complete,
)
from smallctl.lab.sweep.worker import DEFAULT_TARGET, EXIT_COMPLETE, EXIT_INTERRUPTED, WorkerTask

TICK = 0.5
"""Seconds between progress updates while waiting for workers."""


@dataclass(frozen=True)
class RunningRun:
    """A run in progress, for the display.

    Attributes:
        key: Its key.
        attempt: Its attempt number.
        env_steps: Env steps done (from its progress file).
        total: Env steps planned.
        steps_per_second: Its latest iteration's speed, or None.
        reward: Its latest finished training episodes' mean reward, or None.
        cost: Their mean ground-truth cost, or None.
    """

    key: str
    attempt: int
    env_steps: int
    total: int
    steps_per_second: float | None
    reward: float | None
    cost: float | None


@dataclass(frozen=True)
class Snapshot:
    """The sweep's progress at one moment.

    Attributes:
        counts: Runs per status.
        running: The runs in progress.
        env_steps: Env steps done over all runs.
        total: Env steps planned over all runs.
        elapsed: Seconds since this invocation started.
        eta: Estimated seconds to go, from this invocation's speed so far, or None.
        stopping: Whether a stop was requested.
    """

    counts: dict[str, int]
    running: tuple[RunningRun, ...]
    env_steps: int
    total: int
    elapsed: float
    eta: float | None
    stopping: bool


def read_progress(path: Path) -> dict[str, Any]:
    """A worker's progress file, or {} if it is missing or being replaced."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return {}


def failure_reason(returncode: int | None, log_tail: str, executor_reason: str | None) -> str:
    """One line saying why an attempt failed."""
    if returncode is None:
        return executor_reason or "the executor lost the worker"
    lines = [line.strip() for line in log_tail.splitlines() if line.strip() and not line.startswith("=== attempt")]
    errors = [line for line in lines if line.startswith("error:")]
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return f"the worker was killed by {name}" + (f" (last output: {lines[-1][:200]})" if lines else "")
    if errors:
        return errors[-1][len("error:") :].strip()
    return f"the worker exited with code {returncode}" + (f" (last output: {lines[-1][:200]})" if lines else "")


@dataclass
class _Attempt:
    run: PlannedRun
    started: float
    log_offset: int


@dataclass
class Scheduler:
    """Runs ``runs`` on ``executor``, recording into ``state`` (saved in ``folder``).

    Attributes:
        runs: Every planned run of the sweep (complete ones are skipped).
        state: The sweep's records, already reconciled with the run folders.
        folder: The sweep folder.
        executor: Where attempts run.
        workspace: The workspace root the workers use.
        retries: Extra attempts a failed run gets within this invocation.
        target: ``module:function`` the workers train with.
        on_update: Called with a :class:`Snapshot` every tick.
        on_event: Called with a one-line message whenever an attempt starts or ends.
    """

    runs: Sequence[PlannedRun]
    state: SweepState
    folder: SweepFolder
    executor: Executor
    workspace: Path
    retries: int = 0
    target: str = DEFAULT_TARGET
    on_update: Callable[[Snapshot], None] = lambda snapshot: None
    on_event: Callable[[str], None] = lambda message: None
    _attempts: dict[str, _Attempt] = field(default_factory=dict, init=False)
    _tries: dict[str, int] = field(default_factory=dict, init=False)
    _start: float = field(default=0.0, init=False)
    _start_steps: int = field(default=0, init=False)
    _stopping: bool = field(default=False, init=False)

    def run(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        """Run every incomplete run (see the module docstring)."""
        queue = [run for run in self.runs if self.state.records[run.key].status != COMPLETE]
        self._start = time.monotonic()
        self._start_steps = self._steps_done()
        try:
            while queue or self._attempts:
                if not self._stopping and should_stop():
                    self._stopping = True
                    self.executor.interrupt()
                    self.on_event(
                        "stopping: every running run writes a checkpoint and exits; rerun the sweep to continue"
                    )
                while queue and not self._stopping and len(self._attempts) < self.executor.capacity:
                    self._launch(queue.pop(0))
                for ended in self.executor.wait(TICK):
                    retry = self._finish(ended)
                    if retry is not None:
                        queue.append(retry)
                if self._stopping:
                    queue.clear()
                self.on_update(self.snapshot())
        except BaseException:
            self.executor.kill()
            for key in list(self._attempts):
                self._finish(Ended(key, None, "the sweep was aborted"), aborted=True)
            raise
        finally:
            self.state.save(self.folder, self.runs)

    def _launch(self, run: PlannedRun) -> None:
        record = self.state.records[run.key]
        resume = checkpoint_iteration(self.folder.run_dir(run.key)) is not None
        record.attempts += 1
        record.resumes += int(resume)
        record.status = RUNNING
        self._tries[run.key] = self._tries.get(run.key, 0) + 1
        task = WorkerTask(
            key=run.key,
            workspace=str(self.workspace.resolve()),
            run_dir=str(self.folder.run_dir(run.key).resolve()),
            train=run.config.as_dict(),
            progress=str(self.folder.progress_file(run.key).resolve()),
            target=self.target,
        )
        task_file = self.folder.task_file(run.key)
        task.write(task_file)
        self.folder.progress_file(run.key).unlink(missing_ok=True)
        log = self.folder.log_file(run.key)
        offset = log.stat().st_size if log.exists() else 0
        self.executor.start(
            Launch(key=run.key, task_file=task_file.resolve(), log=log.resolve(), cpus=run.config.torch_threads)
        )
        self._attempts[run.key] = _Attempt(run, time.monotonic(), offset)
        self.state.save(self.folder, self.runs)
        self.on_event(f"{'resuming' if resume else 'starting'} {run.label} (attempt {record.attempts})")

    def _finish(self, ended: Ended, aborted: bool = False) -> PlannedRun | None:
        """Record how an attempt ended; return its run if it should be retried now."""
        attempt = self._attempts.pop(ended.key)
        run, record = attempt.run, self.state.records[ended.key]
        progress = read_progress(self.folder.progress_file(run.key))
        record.seconds += time.monotonic() - attempt.started
        record.env_steps = int(progress.get("env_steps") or record.env_steps)
        retry = None
        if ended.returncode == EXIT_COMPLETE and is_complete(run, self.folder.run_dir(run.key)):
            record.status, record.error, record.final = COMPLETE, None, progress.get("final")
            record.env_steps = int(progress.get("env_steps") or run.config.iterations * run.config.batch_steps)
            self.on_event(f"[green]complete[/] {run.label} in {record.seconds / 60:.1f} min")
        elif aborted or ended.returncode == EXIT_INTERRUPTED or (self._stopping and ended.returncode is None):
            record.status = INTERRUPTED
            record.error = ended.reason if aborted else "stopped on request after writing a checkpoint"
            self.on_event(f"[yellow]interrupted[/] {run.label}")
        else:
            if ended.returncode == EXIT_COMPLETE:
                reason = "the worker exited without writing the run's final checkpoint"
            else:
                reason = failure_reason(ended.returncode, self._log_since(run.key, attempt.log_offset), ended.reason)
            record.status, record.error = FAILED, reason
            again = not self._stopping and self._tries[run.key] <= self.retries
            self.on_event(f"[red]failed[/] {run.label}: {reason}" + ("; retrying" if again else ""))
            retry = run if again else None
        self.state.save(self.folder, self.runs)
        return retry

    def _log_since(self, key: str, offset: int) -> str:
        path = self.folder.log_file(key)
        try:
            with open(path, "rb") as handle:
                handle.seek(offset)
                return handle.read()[-20_000:].decode("utf-8", "replace")
        except OSError:
            return ""

    def _steps_done(self) -> int:
        total = 0
        for run in self.runs:
            record = self.state.records[run.key]
            if record.status == COMPLETE:
                total += run.config.iterations * run.config.batch_steps
            elif run.key in self._attempts:
                total += int(read_progress(self.folder.progress_file(run.key)).get("env_steps") or record.env_steps)
            else:
                total += record.env_steps
        return total

    def snapshot(self) -> Snapshot:
        """The sweep's progress now."""
        running = []
        for key, attempt in self._attempts.items():
            progress = read_progress(self.folder.progress_file(key))
            running.append(
                RunningRun(
                    key=key,
                    attempt=self.state.records[key].attempts,
                    env_steps=int(progress.get("env_steps") or 0),
                    total=attempt.run.config.iterations * attempt.run.config.batch_steps,
                    steps_per_second=progress.get("steps_per_second"),
                    reward=progress.get("reward"),
                    cost=progress.get("cost"),
                )
            )
        done = self._steps_done()
        total = sum(run.config.iterations * run.config.batch_steps for run in self.runs)
        elapsed = time.monotonic() - self._start
        rate = (done - self._start_steps) / elapsed if elapsed > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else None
        return Snapshot(
            counts=self.state.counts(),
            running=tuple(running),
            env_steps=done,
            total=total,
            elapsed=elapsed,
            eta=eta,
            stopping=self._stopping,
        )
