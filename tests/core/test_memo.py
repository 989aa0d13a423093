"""The memo cache: compute once, survive restarts, stable keys."""

from __future__ import annotations

import fcntl
import json
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable
from contextlib import closing
from pathlib import Path
from typing import Any

import diskcache
import numpy as np
import pytest

from smallctl.core.memo import Memo, is_damage


def test_computes_once_and_stores_none(tmp_path: Path) -> None:
    calls: list[int] = []
    with Memo(tmp_path / "cache") as memo:
        for _ in range(3):
            assert memo.get_or_compute(("model", 1, "text"), lambda: calls.append(1) or [0.5, 0.25]) == [0.5, 0.25]
        assert memo.get_or_compute(("nothing",), lambda: calls.append(2)) is None
        assert memo.get_or_compute(("nothing",), lambda: calls.append(3)) is None
        assert ("model", 1, "text") in memo and ("model", 2, "text") not in memo
    assert calls == [1, 2]


def test_keys_are_stable_and_distinguish_parts() -> None:
    assert Memo.key("m", 1, "a b") == Memo.key("m", 1, "a b")
    assert Memo.key("m", 1, "a b") != Memo.key("m", 2, "a b")
    assert Memo.key("ab", "c") != Memo.key("a", "bc")


def test_a_value_computed_in_one_process_is_a_hit_in_the_next(tmp_path: Path) -> None:
    directory = tmp_path / "cache"
    write = (
        f"from smallctl.core.memo import Memo; "
        f"print(Memo({str(directory)!r}).get_or_compute(('k', 'text'), lambda: 'computed'))"
    )
    read = (
        f"from smallctl.core.memo import Memo\n"
        f"def fail(): raise SystemExit('recomputed')\n"
        f"print(Memo({str(directory)!r}).get_or_compute(('k', 'text'), fail))"
    )
    first = subprocess.run([sys.executable, "-c", write], capture_output=True, text=True, check=True)
    second = subprocess.run([sys.executable, "-c", read], capture_output=True, text=True, check=True)
    assert first.stdout.strip() == second.stdout.strip() == "computed"


def test_a_process_killed_mid_compute_leaves_a_usable_cache(tmp_path: Path) -> None:
    directory = tmp_path / "cache"
    with Memo(directory) as memo:
        memo.get_or_compute(("kept",), lambda: "yes")
    die = (
        "import os, signal\n"
        f"from smallctl.core.memo import Memo\n"
        f"m = Memo({str(directory)!r})\n"
        "m.get_or_compute(('lost',), lambda: os.kill(os.getpid(), signal.SIGKILL))\n"
    )
    assert subprocess.run([sys.executable, "-c", die]).returncode == -9
    with Memo(directory) as memo:
        assert memo.get(("kept",)) == "yes"
        assert ("lost",) not in memo
        assert memo.get_or_compute(("lost",), lambda: "now") == "now"


# A damaged cache heals itself: moved aside (kept), one note, a fresh cache in its place.

NOTE = "note: the memo cache"


def _filled(directory: Path, entries: int = 3000) -> None:
    """A cache in ``directory`` holding ``entries`` embedding-like values under Memo's keys (one transaction: fast)."""
    with diskcache.Cache(str(directory)) as cache, cache.transact():
        for i in range(entries):
            cache.set(Memo.key("k", i), [float(i)] * 40)


def _overwritten(database: Path) -> None:
    database.write_bytes(bytes(range(256)) * 64)


def _pages_overwritten(database: Path) -> None:
    """Keep SQLite's header page, overwrite everything after it."""
    data = database.read_bytes()
    database.write_bytes(data[:4096] + b"\xa5" * (len(data) - 4096))


def _truncated(database: Path) -> None:
    data = database.read_bytes()
    database.write_bytes(data[: len(data) // 2])


def _not_sqlite(database: Path) -> None:
    database.write_text("these are not the answers you are looking for\n" * 40)


def _aside(directory: Path) -> list[Path]:
    return sorted(directory.parent.glob(f"{directory.name}.corrupt-*"))


@pytest.mark.parametrize(
    ("damage", "problem"),
    [
        (_overwritten, "file is not a database"),
        (_pages_overwritten, "database disk image is malformed"),
        (_truncated, "database disk image is malformed"),
        (_not_sqlite, "file is not a database"),
    ],
)
def test_a_damaged_cache_is_moved_aside_and_a_fresh_one_works(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], damage: Callable[[Path], None], problem: str
) -> None:
    directory = tmp_path / "cache"
    _filled(directory)
    damage(directory / "cache.db")
    damaged = (directory / "cache.db").read_bytes()
    with Memo(directory) as memo:
        assert len(memo) == 0 and ("k", 1) not in memo
        assert memo.get_or_compute(("new",), lambda: "fresh") == "fresh"
        assert memo.get_or_compute(("new",), lambda: "recomputed") == "fresh"
    (aside,) = _aside(directory)
    assert (aside / "cache.db").read_bytes() == damaged  # kept as it was, not deleted
    (note,) = capsys.readouterr().err.strip().splitlines()
    assert note == f"{NOTE} {directory} was damaged ({problem}); moved it to {aside} and started a fresh one"
    with Memo(directory) as memo:  # the fresh cache persists and is healthy: no second note, no second move
        assert memo.get(("new",)) == "fresh"
    assert capsys.readouterr().err == "" and _aside(directory) == [aside]


def test_an_empty_cache_file_is_an_empty_cache(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    directory = tmp_path / "cache"
    directory.mkdir()
    (directory / "cache.db").write_bytes(b"")  # SQLite reads a zero-length file as an empty database
    with Memo(directory) as memo:
        assert memo.get_or_compute(("k",), lambda: "v") == "v" and len(memo) == 1
    assert _aside(directory) == [] and capsys.readouterr().err == ""


def test_damage_found_mid_run_heals_and_the_run_goes_on(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    directory = tmp_path / "cache"
    _filled(directory)
    database = directory / "cache.db"
    data = database.read_bytes()
    database.write_bytes(data[: len(data) // 2] + b"\xa5" * (len(data) - len(data) // 2))  # the tables' far pages only
    with Memo(directory) as memo:
        assert capsys.readouterr().err == ""  # opening still works: the damage is met by a later lookup
        assert memo.get_or_compute(("k", 2999), lambda: "recomputed") == "recomputed"
        assert memo.get(("k", 2999)) == "recomputed"
    assert len(_aside(directory)) == 1
    (note,) = capsys.readouterr().err.strip().splitlines()
    assert note.startswith(f"{NOTE} {directory} was damaged (database disk image is malformed)")


def test_a_healthy_cache_is_never_moved(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    directory = tmp_path / "cache"
    _filled(directory, entries=10)
    with Memo(directory) as memo:
        assert len(memo) == 10 and memo.get(("k", 3)) == [3.0] * 40
    assert _aside(directory) == [] and not (tmp_path / ".cache.lock").exists() and capsys.readouterr().err == ""


def _raising(error: Exception) -> Callable[..., Any]:
    def fail(*args: object, **kwargs: object) -> Any:
        raise error

    return fail


def _sqlite_error(kind: type[sqlite3.Error], message: str, code: int) -> sqlite3.Error:
    """The exception SQLite raises with ``message`` and result ``code``."""
    error = kind(message)
    error.sqlite_errorcode = code
    return error


def test_a_damage_report_about_a_cache_already_replaced_leaves_it_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # What a process that lost the race sees: its connection failed, but the cache now at the path is sound.
    directory = tmp_path / "cache"
    _filled(directory, entries=10)
    with Memo(directory) as memo:
        failing = memo._cache
        failing.get = _raising(
            _sqlite_error(sqlite3.DatabaseError, "database disk image is malformed", sqlite3.SQLITE_CORRUPT)
        )
        assert memo.get(("k", 3)) == [3.0] * 40  # reopened and retried
        assert memo._cache is not failing
    assert _aside(directory) == [] and capsys.readouterr().err == ""


def test_other_sqlite_errors_are_not_damage(tmp_path: Path) -> None:
    directory = tmp_path / "cache"
    locked = _sqlite_error(sqlite3.OperationalError, "database is locked", sqlite3.SQLITE_BUSY)
    with Memo(directory) as memo:
        memo._cache.get = _raising(locked)
        with pytest.raises(sqlite3.OperationalError, match="database is locked"):
            memo.get(("k",))
    assert _aside(directory) == [] and not is_damage(locked)
    with closing(sqlite3.connect(":memory:")) as connection, pytest.raises(sqlite3.OperationalError) as no_table:
        connection.execute("SELECT * FROM Cache")
    assert not is_damage(no_table.value)


def _blocked_on(lock: Path) -> int:
    """How many processes wait for an flock on the file ``lock`` (Linux's /proc/locks marks them "->")."""
    inode = f":{lock.stat().st_ino}"
    return sum(
        1
        for line in Path("/proc/locks").read_text().splitlines()
        if "->" in line.split() and line.split()[-3].endswith(inode)
    )


def test_processes_racing_on_a_damaged_cache_all_go_on_and_it_is_moved_once(tmp_path: Path) -> None:
    directory = tmp_path / "cache"
    _filled(directory, entries=10)
    _overwritten(directory / "cache.db")
    lock = tmp_path / ".cache.lock"
    script = (
        "import os\nfrom smallctl.core.memo import Memo\n"
        f"print(Memo({str(directory)!r}).get_or_compute(('k',), lambda: os.getpid()))\n"
    )
    with open(lock, "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)  # every worker meets the damage, then waits here to move it
        workers = [
            subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for _ in range(3)
        ]
        deadline = time.monotonic() + 120
        while (
            _blocked_on(lock) < len(workers) and time.monotonic() < deadline and all(w.poll() is None for w in workers)
        ):
            time.sleep(0.05)
        assert _blocked_on(lock) == len(workers)
    outputs = [worker.communicate(timeout=120) for worker in workers]
    assert [worker.returncode for worker in workers] == [0] * len(workers), outputs
    assert (
        sum(err.count(NOTE) for _, err in outputs) == 1
    )  # the first to get the lock moved it; the others found it fresh
    assert len(_aside(directory)) == 1
    with Memo(directory) as memo:
        assert memo.get(("k",)) in {int(out) for out, _ in outputs}


class _StubEncoder:
    """Stands in for the sentence encoder, storing its embeddings in the memo as the real one does."""

    model_id = "stub-encoder"

    def __init__(self, memo: Memo) -> None:
        self.memo = memo

    def encode(self, texts: list[str]) -> np.ndarray:
        return np.array(
            [self.memo.get_or_compute(("stub", text), lambda: [1.0, 0.0]) for text in texts], dtype=np.float32
        )


def test_cli_cost_with_a_damaged_cache_heals_and_exits_0(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The real encoder takes about a minute to load on 2 busy cores; everything else is the real command.
    from smallctl.app import cli  # here, not at the top: the CLI imports every stage, the tests above need none
    from smallctl.language import query as cost_stage

    monkeypatch.setattr(cost_stage, "load_encoder", lambda spec, memo: _StubEncoder(memo))
    workspace = tmp_path / "workspace"
    _filled(workspace / "cache", entries=200)
    _pages_overwritten(workspace / "cache" / "cache.db")  # "database disk image is malformed"
    argv = [
        "--workspace",
        str(workspace),
        "cost",
        "Stay out of the water.",
        "Agent is on a water tile.",
        "--no-finetune",
        "--no-condense",
        "--no-verify",
        "--json",
    ]
    code = cli.main(argv)
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert json.loads(captured.out)["cost"] == 1.0
    (aside,) = _aside(workspace / "cache")
    assert captured.err.strip().splitlines() == [
        f"{NOTE} {workspace / 'cache'} was damaged (database disk image is malformed); moved it to {aside} and "
        "started a fresh one"
    ]
    with Memo(workspace / "cache") as memo:
        assert memo.get(("stub", "Agent is on a water tile.")) == [1.0, 0.0]
