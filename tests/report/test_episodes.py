"""Reports' episode GIFs: one per env, from a real (tiny) trained run, or a reason when there is none."""

from PIL import Image

from smallctl.app import cli
from smallctl.core.constraint import Constraint
from smallctl.core.workspace import Workspace
from smallctl.lab.report.build import make_report
from smallctl.lab.report.episodes import most_forbidding_row, shown_run
from smallctl.lab.report.runs import load_run

SPREAD = ["--env", "mpe2.simple_spread_v4:parallel_env", "--env-kwargs", '{"N": 2, "max_cycles": 12}']
TINY = ["--num-envs", "2", "--rollout-steps", "50", "--minibatch-size", "64", "--torch-threads", "1", "--steps", "100"]


def test_a_report_shows_one_captioned_episode_per_env_and_says_why_a_panel_has_none(tmp_path, make_run, capsys):
    assert cli.main(["--workspace", str(tmp_path), "train", *SPREAD, "--algo", "mappo-lag", *TINY]) == 0, (
        capsys.readouterr().err
    )
    (trained,) = (tmp_path / "runs").glob("mpe2*")
    untrained = make_run("by-hand", env="grid-random")  # no checkpoint, and no cost table in this workspace
    out = tmp_path / "report"
    result = make_report([trained, untrained], out, Workspace(tmp_path), command="smallctl report", commit="abc")

    gif = out / "episode-mpe2_simple_spread_v4-parallel_env.gif"
    assert gif in result.files
    with Image.open(gif) as image:
        assert image.n_frames == 13  # the first frame and one per step (the env renders at 10 fps)
    text = (out / "report.md").read_text()
    assert "## One episode per env" in text and f"]({gif.name})" in text and "mappo-lag, seed 0" in text
    assert "- grid-random: no GIF (" in text
    assert not list(out.glob("episode-grid-random*"))


def test_the_gif_shows_safe_algorithms_first_and_the_constraint_that_forbids_most(make_run):
    runs = [
        load_run(make_run(name, algo=algo, seed=seed))
        for name, algo, seed in (
            ("a", "mappo", 0),
            ("b", "small-mappo", 1),
            ("c", "small-mappo", 0),
            ("d", "happo-lag", 0),
        )
    ]
    assert (shown_run(runs).line.algo, shown_run(runs).seed) == ("small-mappo", 0)

    class Table:
        constraints = (
            Constraint("x", forbids=("lava",)),
            Constraint("y", forbids=("lava", "water"), collisions=True),
            Constraint("z", forbids=("water", "grass"), collisions=True),
        )

    assert most_forbidding_row(Table(), [0, 1, 2]) == 1  # ties go to the first
    assert most_forbidding_row(Table(), [0, 2]) == 2
