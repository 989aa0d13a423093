"""The memo cache: compute once, survive restarts, stable keys."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from smallctl.memo import Memo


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
    write = f"from smallctl.memo import Memo; print(Memo({str(directory)!r}).get_or_compute(('k', 'text'), lambda: 'computed'))"
    read = (
        f"from smallctl.memo import Memo\n"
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
        f"from smallctl.memo import Memo\n"
        f"m = Memo({str(directory)!r})\n"
        "m.get_or_compute(('lost',), lambda: os.kill(os.getpid(), signal.SIGKILL))\n"
    )
    assert subprocess.run([sys.executable, "-c", die]).returncode == -9
    with Memo(directory) as memo:
        assert memo.get(("kept",)) == "yes"
        assert ("lost",) not in memo
        assert memo.get_or_compute(("lost",), lambda: "now") == "now"
