"""CLI error reporting: one line, exit 2 for user errors, 1 for internal ones, 130 for Ctrl-C,
tracebacks with --debug."""

from __future__ import annotations

from pathlib import Path

import pytest

from smallctl.app import cli
from smallctl.app.commands import envs as envs_command
from smallctl.core.workspace import resolve_workspace


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_help_lists_the_commands(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["--help"], capsys)
    assert code == 0 and "envs" in out and "rollout" in out


def test_envs_lists_every_registered_id(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["envs"], capsys)
    assert code == 0 and "grid-onepath" in out and "grid-random" in out


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["rollout", "--env", "no-such-env"], "unknown env id 'no-such-env'"),
        (["rollout", "--no-such-option"], "No such option"),
        (["rollout", "--episodes", "many"], "Invalid value for '--episodes'"),
        (["rollout", "--episodes", "0"], "--episodes must be at least 1"),
        (["rollout", "--policy", "clever"], "--policy must be one of random, scripted, not 'clever'"),
        (["no-such-command"], "No such command"),
        (["rollout", "--gif", "/proc/no-such-folder/x.gif"], "cannot write /proc/no-such-folder/x.gif"),
    ],
)
def test_user_errors_are_one_line_with_exit_code_2(
    argv: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run(argv, capsys)
    assert code == 2
    assert expected in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_internal_errors_exit_1_and_debug_shows_the_traceback(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def broken() -> list[object]:
        raise RuntimeError("registry exploded")

    monkeypatch.setattr(envs_command, "registered_envs", broken)
    code, _, err = run(["envs"], capsys)
    assert code == 1 and "internal error" in err and "--debug" in err and len(err.strip().splitlines()) == 1
    with pytest.raises(RuntimeError, match="registry exploded"):
        cli.main(["--debug", "envs"])


def test_ctrl_c_inside_any_command_is_one_line_and_exit_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def interrupted() -> list[object]:
        raise KeyboardInterrupt

    monkeypatch.setattr(envs_command, "registered_envs", interrupted)
    code, out, err = run(["envs"], capsys)  # typer alone would return 130 and print nothing
    assert code == 130 and err.strip() == f"error: {cli.INTERRUPTED}" and not out
    with pytest.raises(cli.Interrupted):
        cli.main(["--debug", "envs"])


def test_workspace_comes_from_option_then_variable_then_default(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.delenv("SMALLCTL_WORKSPACE", raising=False)
    assert resolve_workspace(None).root == Path("smallctl-workspace")
    monkeypatch.setenv("SMALLCTL_WORKSPACE", str(tmp_path / "from-env"))
    assert resolve_workspace(None).root == tmp_path / "from-env"
    assert resolve_workspace(tmp_path / "opt").root == tmp_path / "opt"
    workspace = resolve_workspace(tmp_path / "opt").ensure()
    assert all(p.is_dir() for p in (workspace.cache, workspace.artifacts, workspace.runs, workspace.models))
