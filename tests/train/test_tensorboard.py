"""TensorBoard event files of a run: read back, grouped tags, only what applies, rewritten on resume."""

import math

import pytest

from smallctl.core.workspace import Workspace
from smallctl.lab.report.build import make_report
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.train.run import METRICS_FILE, RunFolder
from smallctl.runs.tensorboard import EVENT_FILES, read_scalars, tag
from smallctl.runs.train import resume_training, start_training

TINY = {
    "num_envs": 2,
    "rollout_steps": 100,
    "minibatch_size": 64,
    "eval_episodes": 2,
    "eval_interval": 2,
    "torch_threads": 1,
}


def _train(tmp_path, shortcut_env, cost_model_for, algo, steps):
    config = TrainConfig(env=shortcut_env, algo=algo, steps=steps, **TINY)
    return start_training(config, Workspace(tmp_path), cost_model=cost_model_for(shortcut_env))


def test_every_scalar_of_the_metrics_rows_is_read_back_at_its_env_steps(tmp_path, shortcut_env, cost_model_for):
    result = _train(tmp_path, shortcut_env, cost_model_for, "small-happo", 600)
    rows = RunFolder(result.run).read_rows(METRICS_FILE)
    scalars = read_scalars(result.run)
    for column in (
        "reward",
        "cost",
        "cost_hazard",
        "cost_collision",
        "cost_predicted",
        "violation_rate",
        "lambda_0",
        "lambda_1",
        "approx_kl",
        "clipfrac",
        "entropy",
        "explained_variance",
        "still_share",
        "steps_per_second",
    ):
        points = scalars[tag(column)]
        finite = [(r["env_steps"], r[column]) for r in rows if not math.isnan(r[column])]
        assert [step for step, _ in points] == [step for step, _ in finite], column
        assert [value for _, value in points] == pytest.approx([value for _, value in finite], rel=1e-5), column
    groups = {name.split("/")[0] for name in scalars}
    assert groups == {
        "reward",
        "cost",
        "lagrange",
        "ppo",
        "speed",
        "eval",
    }  # every column the trainer writes has its group
    assert "cost/cost_vase" not in scalars  # grid has no vases
    assert [step for step, _ in scalars["eval/reward"]] == [400, 600]  # every evaluation, the final one last
    assert scalars["eval/reward"][-1][1] == pytest.approx(result.evaluation["reward"], rel=1e-5)


def test_algorithms_log_no_multiplier_and_no_predicted_cost_they_do_not_have(tmp_path, shortcut_env, cost_model_for):
    result = _train(tmp_path, shortcut_env, cost_model_for, "mappo", 200)
    scalars = read_scalars(result.run)
    assert not any(name.startswith("lagrange/") for name in scalars)
    assert "cost/cost_predicted" not in scalars and "eval/cost_predicted" not in scalars
    assert {"reward/reward", "cost/cost", "ppo/approx_kl", "speed/steps_per_second", "eval/cost_hazard"} <= set(scalars)


def test_a_resumed_run_rewrites_its_history_into_one_event_file(tmp_path, shortcut_env, cost_model_for):
    result = _train(tmp_path, shortcut_env, cost_model_for, "mappo-lag", 400)
    workspace = Workspace(tmp_path)
    resume_training(result.run, workspace, steps=600, cost_model=cost_model_for(shortcut_env))
    assert len(list(result.run.glob(EVENT_FILES))) == 1
    scalars = read_scalars(result.run)
    assert [step for step, _ in scalars["speed/steps_per_second"]] == [200, 400, 600]
    assert [step for step, _ in scalars["eval/reward"]] == [400, 600]


def test_a_report_reads_the_parquet_files_alone(tmp_path, shortcut_env, cost_model_for):
    result = _train(tmp_path, shortcut_env, cost_model_for, "mappo-lag", 400)
    for path in result.run.glob(EVENT_FILES):
        path.unlink()
    report = make_report(
        [result.run], tmp_path / "out", Workspace(tmp_path), command="smallctl report RUN", commit="x", gifs=False
    )
    assert report.runs == 1 and "mappo-lag" in (tmp_path / "out" / "results.csv").read_text()


def test_tags_group_columns_and_keep_unknown_ones():
    assert tag("lambda_1") == "lagrange/lambda_1"
    assert tag("cost_estimate_0") == "lagrange/cost_estimate_0"
    assert tag("training_cost_0") == "cost/training_cost_0"
    assert tag("cost_adv_std_1") == "ppo/cost_adv_std_1"
    assert tag("seconds") == "speed/seconds"
    assert tag("brand_new_metric") == "other/brand_new_metric"
