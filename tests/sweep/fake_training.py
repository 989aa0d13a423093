"""A stand-in for the trainer in the scheduler's tests (imported by worker subprocesses).

It "trains" by writing one empty checkpoint file per iteration into the run folder, the
way the real trainer names them, and reports progress. Environment variables make it
misbehave, so the tests can check what the sweep does about it:

- ``FAKE_TRAIN_CRASH="<key part>:<iteration>:<marker folder>"``: the first attempt of a
  matching run kills itself with SIGKILL before that iteration (the marker folder
  remembers which runs crashed already);
- ``FAKE_TRAIN_FAIL="<key part>"``: a matching run raises a ConfigError;
- ``FAKE_TRAIN_DELAY``: seconds per iteration (default 0.01).

Every attempt appends the iteration it starts from to ``<run>/attempts.txt``.
"""

import os
import signal
import time
from pathlib import Path

from smallctl.core.errors import ConfigError
from smallctl.lab.sweep.state import checkpoint_iteration
from smallctl.lab.sweep.worker import WorkerOutcome
from smallctl.rl.algos.config import TrainConfig


def _crash_point(key):
    spec = os.environ.get("FAKE_TRAIN_CRASH")
    if not spec:
        return None
    part, iteration, marker = spec.split(":", 2)
    if part not in key or (Path(marker) / key).exists():
        return None
    return int(iteration), Path(marker) / key


def train(task, *, on_progress, should_stop):
    config = TrainConfig.from_dict(task.train)
    if os.environ.get("FAKE_TRAIN_FAIL") and os.environ["FAKE_TRAIN_FAIL"] in task.key:
        raise ConfigError("the fake trainer was told to fail", "unset FAKE_TRAIN_FAIL")
    run = Path(task.run_dir)
    (run / "checkpoints").mkdir(parents=True, exist_ok=True)
    done = checkpoint_iteration(run) or 0
    with open(run / "attempts.txt", "a") as log:
        log.write(f"{done}\n")
    crash = _crash_point(task.key)
    delay = float(os.environ.get("FAKE_TRAIN_DELAY", "0.01"))
    for iteration in range(done + 1, config.iterations + 1):
        if crash is not None and iteration == crash[0]:
            crash[1].parent.mkdir(parents=True, exist_ok=True)
            crash[1].touch()
            os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(delay)
        (run / "checkpoints" / f"ckpt-{iteration:08d}.pt").write_bytes(b"")
        on_progress(
            {
                "env_steps": iteration * config.batch_steps,
                "reward": float(iteration),
                "cost_hazard": 1.0,
                "cost_collision": 0.0,
                "steps_per_second": 1000.0,
            }
        )
        if should_stop():
            return WorkerOutcome(iteration * config.batch_steps, True, done > 0, None)
    final = {"reward": float(config.iterations), "cost": 1.0 + config.seed}
    return WorkerOutcome(config.iterations * config.batch_steps, False, done > 0, final)
