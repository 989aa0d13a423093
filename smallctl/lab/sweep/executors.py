"""Where a sweep's runs execute: local processes (``--workers N``) or Ray tasks (``--ray``).

Either way every run is one worker subprocess (``python -m smallctl.lab.sweep.worker TASK.json``,
see :mod:`smallctl.lab.sweep.worker`) with its output appended to the run's log, so a crash ends
only that run. An executor starts runs, reports the ones that ended with their exit code,
and can ask every running one to stop (SIGINT: the worker checkpoints and exits) or end them.

- :class:`LocalExecutor` keeps up to ``workers`` subprocesses on this machine.
- :class:`RayExecutor` runs each worker inside a Ray task that reserves the run's CPUs (its
  torch threads), on a local Ray instance it starts (``ray.init(num_cpus=...)``) or on an
  existing cluster (``ray.init(address=...)``). On a cluster every node needs smallctl
  installed and the workspace at the same path (a shared filesystem): workers read the cost
  tables from it and write their run folders into it. Ray is an optional extra
  (``pip install 'smallctl[ray]'``), imported only here, only when asked for.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from smallctl.core.errors import ConfigError
from smallctl.lab.sweep.worker import PARENT_VARIABLE

STOP_GRACE = 120.0
"""Seconds a worker inside a cancelled Ray task gets to write its checkpoint before it is killed."""

WORKER_MODULE = "smallctl.lab.sweep.worker"


@dataclass(frozen=True)
class Launch:
    """One attempt of one run, as an executor sees it.

    Attributes:
        key: The run's key.
        task_file: The worker's task file.
        log: The log its output is appended to.
        cpus: CPUs the run uses (its torch threads).
    """

    key: str
    task_file: Path
    log: Path
    cpus: int


@dataclass(frozen=True)
class Ended:
    """An attempt that ended.

    Attributes:
        key: The run's key.
        returncode: The worker's exit code (negative: killed by that signal), or None when
            the executor lost the worker (e.g. a Ray node died); ``reason`` then says why.
        reason: The executor's explanation when ``returncode`` is None.
    """

    key: str
    returncode: int | None
    reason: str | None = None


class Executor(Protocol):
    """What the scheduler needs from an executor."""

    description: str
    """One line naming the executor and its size, e.g. ``"2 local workers"``."""
    capacity: int
    """How many runs may run at once."""

    def start(self, launch: Launch) -> None:
        """Start ``launch``'s worker."""

    def wait(self, timeout: float) -> list[Ended]:
        """The attempts that ended, waiting up to ``timeout`` seconds for the first one."""

    def interrupt(self) -> None:
        """Ask every running worker to stop after writing a checkpoint."""

    def kill(self) -> None:
        """End every running worker now."""

    def close(self) -> None:
        """Release the executor (ending any worker still running)."""


def spawn_worker(task_file: Path, log: Path, cpus: int, python: str = sys.executable) -> subprocess.Popen[bytes]:
    """Start a worker for ``task_file`` in its own session, its output appended to ``log``.

    Its own session keeps a terminal's Ctrl-C from reaching it directly: the sweep decides
    when its workers stop, and forwards the signal itself.
    """
    log.parent.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1", **{PARENT_VARIABLE: str(os.getpid())})
    env.setdefault("OMP_NUM_THREADS", str(cpus))
    with open(log, "ab") as out:
        out.write(
            f"=== attempt started {time.strftime('%Y-%m-%d %H:%M:%S')} on {socket.gethostname()} by pid "
            f"{os.getpid()} ===\n".encode()
        )
        out.flush()
        return subprocess.Popen(
            [python, "-m", WORKER_MODULE, str(task_file)],
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            start_new_session=True,
        )


class LocalExecutor:
    """Up to ``workers`` worker subprocesses on this machine."""

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ConfigError(f"--workers must be at least 1, not {workers}", "pass --workers 1 or more")
        self.capacity = workers
        self.description = f"{workers} local worker{'s' if workers != 1 else ''}"
        self.running: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, launch: Launch) -> None:
        self.running[launch.key] = spawn_worker(launch.task_file, launch.log, launch.cpus)

    def wait(self, timeout: float) -> list[Ended]:
        deadline = time.monotonic() + timeout
        while True:
            ended = [Ended(key, code) for key, process in self.running.items() if (code := process.poll()) is not None]
            for item in ended:
                del self.running[item.key]
            if ended or not self.running or time.monotonic() >= deadline:
                return ended
            time.sleep(0.05)

    def interrupt(self) -> None:
        for process in self.running.values():
            process.send_signal(signal.SIGINT)

    def kill(self) -> None:
        for process in self.running.values():
            process.kill()
        for process in self.running.values():
            process.wait()

    def close(self) -> None:
        self.kill()
        self.running.clear()


def run_worker_to_end(task_file: str, log: str, cpus: int) -> int:
    """Run one worker subprocess to its end and return its exit code (the body of a Ray task).

    ``ray.cancel`` raises KeyboardInterrupt here: the worker then gets SIGINT and
    :data:`STOP_GRACE` seconds to write its checkpoint before it is killed.
    """
    process = spawn_worker(Path(task_file), Path(log), cpus)
    try:
        return process.wait()
    except KeyboardInterrupt:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=STOP_GRACE)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        raise


def import_ray() -> Any:
    """The ``ray`` module; a one-line ConfigError with the install command if it is missing."""
    try:
        import ray
    except ImportError:
        raise ConfigError(
            "--ray needs the 'ray' package, which is not installed", "pip install 'smallctl[ray]'"
        ) from None
    return ray


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return f"{error.__class__.__name__}: {text[:300]}"


class RayExecutor:
    """Each run a Ray task reserving ``cpus`` CPUs, on a local instance or an existing cluster.

    Args:
        address: An existing cluster's address (``ray://host:10001``, ``host:6379`` or
            ``auto``), or None to start a local instance for the sweep.
        num_cpus: CPUs of the local instance (ignored with ``address``).
        cpus_per_run: CPUs each run's task reserves (its torch threads).
    """

    def __init__(self, address: str | None, num_cpus: int, cpus_per_run: int) -> None:
        ray = import_ray()
        self.ray = ray
        if address:
            ray.init(address=address, log_to_driver=False, logging_level="WARNING")
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, logging_level="WARNING")
        cpus = int(ray.cluster_resources().get("CPU", 0))
        self.capacity = max(1, cpus // cpus_per_run)
        where = f"the Ray cluster at {address}" if address else "a local Ray instance"
        self.description = f"Ray tasks on {where} ({cpus} CPUs, {cpus_per_run} per run)"
        self.task = ray.remote(run_worker_to_end).options(num_cpus=cpus_per_run, max_retries=0)
        self.running: dict[Any, str] = {}

    def start(self, launch: Launch) -> None:
        self.running[self.task.remote(str(launch.task_file), str(launch.log), launch.cpus)] = launch.key

    def wait(self, timeout: float) -> list[Ended]:
        if not self.running:
            return []
        refs = list(self.running)
        ready, _ = self.ray.wait(refs, num_returns=1, timeout=timeout)
        if ready:
            ready, _ = self.ray.wait(refs, num_returns=len(refs), timeout=0)
        ended = []
        for ref in ready:
            key = self.running.pop(ref)
            try:
                ended.append(Ended(key, int(self.ray.get(ref))))
            except Exception as error:  # the task was cancelled, or its worker or node died
                ended.append(Ended(key, None, f"Ray lost the task ({_one_line(error)})"))
        return ended

    def interrupt(self) -> None:
        for ref in self.running:
            self.ray.cancel(ref)

    def kill(self) -> None:
        for ref in self.running:
            self.ray.cancel(ref, force=True)

    def close(self) -> None:
        self.kill()
        self.running.clear()
        self.ray.shutdown()
