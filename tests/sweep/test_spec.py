"""The TOML sweep spec: the shipped experiment files parse, and every bad key is a one-line error
naming file and key."""

from pathlib import Path

import pytest

from smallctl.core.errors import ConfigError
from smallctl.lab.sweep.plan import plan_runs
from smallctl.lab.sweep.spec import BUDGETS, for_constraint_set, load_spec, spec_from_options

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
BASE = """
title = "t"
[grid]
envs = ["grid-onepath"]
algos = ["mappo", "small-mappo"]
seeds = 2
[quick]
steps = 1000
"""


def write(tmp_path, text, name="exp.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", ["grid", "goal", "agents4", "oracle", "ablation"])
@pytest.mark.parametrize("budget", BUDGETS)
def test_every_shipped_experiment_parses_in_both_budgets(name, budget):
    spec = load_spec(EXPERIMENTS / f"{name}.toml", budget)
    assert spec.name == f"{name}-{budget}" and spec.budget == budget and spec.steps > 0 and spec.title and spec.note
    assert len(spec.axes.seeds) == 3


def test_goal_quick_trains_point_and_one_ant_run_per_layout_and_full_keeps_ant():
    quick, full = (load_spec(EXPERIMENTS / "goal.toml", b) for b in BUDGETS)
    point = [env for env in quick.axes.envs if env.startswith("goal-point-")]
    ant = [env for env in quick.axes.envs if env.startswith("goal-ant-")]
    assert len(point) == 3 and len(ant) == 3 and len(quick.axes.envs) == 6 and "Point" in quick.note
    assert all(quick.algos_for(env) == quick.axes.algos and quick.seeds_for(env) == (0, 1, 2) for env in point)
    assert all(quick.algos_for(env) == ("mappo",) and quick.seeds_for(env) == (0,) for env in ant)
    assert {"goal-ant-easy", "goal-ant-medium", "goal-ant-hard"} <= set(full.axes.envs) and len(full.axes.envs) == 9


def test_budget_table_overrides_axes_and_merges_train_options(tmp_path):
    text = BASE + "num_envs = 4\nn_agents = [4]\n[quick.train]\nactor_lr = 1e-4\n[train]\ngamma = 0.9\nnum_envs = 8\n"
    spec = load_spec(write(tmp_path, text), "quick")
    assert spec.axes.seeds == (0, 1) and spec.axes.n_agents == (4,) and spec.axes.variants == ("full",)
    assert dict(spec.train) == {"gamma": 0.9, "num_envs": 4, "actor_lr": 1e-4}


def test_per_env_tables_give_one_env_its_own_steps_and_options(tmp_path):
    text = BASE.replace('envs = ["grid-onepath"]', 'envs = ["grid-onepath", "grid-random"]') + (
        "eval_episodes = 50\n[quick.train]\ngamma = 0.9\n"
        '[quick.per_env."grid-random"]\nsteps = 3000\nnum_envs = 8\ntrain = { gamma = 0.99 }\n'
    )
    spec = load_spec(write(tmp_path, text), "quick")
    assert (spec.steps_for("grid-onepath"), spec.steps_for("grid-random")) == (1000, 3000)
    assert spec.train_for("grid-onepath") == {"gamma": 0.9, "eval_episodes": 50}
    assert spec.train_for("grid-random") == {"gamma": 0.99, "eval_episodes": 50, "num_envs": 8}
    assert spec.as_dict()["per_env"] == {"grid-random": {"steps": 3000, "train": {"gamma": 0.99, "num_envs": 8}}}


def test_options_that_may_be_unset_take_a_value_of_their_type(tmp_path):
    text = BASE + "[quick.train]\ntarget_kl = 0.02\ncost_limit = 25\n"
    assert dict(load_spec(write(tmp_path, text), "quick").train) == {"target_kl": 0.02, "cost_limit": 25.0}
    with pytest.raises(ConfigError, match="quick.train.target_kl: must be a number"):
        load_spec(write(tmp_path, BASE + '[quick.train]\ntarget_kl = "high"\n'), "quick")


def test_per_env_tables_may_narrow_one_envs_algos_and_seeds(tmp_path):
    text = BASE.replace('envs = ["grid-onepath"]', 'envs = ["grid-onepath", "grid-random"]') + (
        '[quick.per_env."grid-random"]\nalgos = ["mappo"]\nseeds = [1]\n'
    )
    spec = load_spec(write(tmp_path, text), "quick")
    assert (spec.algos_for("grid-onepath"), spec.seeds_for("grid-onepath")) == (("mappo", "small-mappo"), (0, 1))
    assert (spec.algos_for("grid-random"), spec.seeds_for("grid-random")) == (("mappo",), (1,))
    assert spec.as_dict()["per_env"] == {"grid-random": {"steps": None, "train": {}, "algos": ["mappo"], "seeds": [1]}}


@pytest.mark.parametrize(
    ("per_env", "expected"),
    [
        (
            '[quick.per_env."grid-random"]\nsteps = 5',
            "exp.toml: quick.per_env.grid-random: names an env the grid does not train",
        ),
        ('[quick.per_env."grid-onepath"]\nstesp = 5', "exp.toml: quick.per_env.grid-onepath.stesp: unknown key"),
        (
            '[quick.per_env."grid-onepath"]\nsteps = 0',
            "exp.toml: quick.per_env.grid-onepath.steps: must be a whole number >= 1",
        ),
        (
            '[quick.per_env."grid-onepath"]\ntrain = { seed = 1 }',
            "exp.toml: quick.per_env.grid-onepath.train.seed: is set by the grid axis seeds",
        ),
        (
            '[quick.per_env."grid-onepath"]\nnum_envs = 2\ntrain = { num_envs = 4 }',
            "is also set in quick.per_env.grid-onepath.train",
        ),
        ("[quick]\nper_env = 3", "exp.toml: quick.per_env: must be a table"),
        (
            '[quick.per_env."grid-onepath"]\nalgos = ["happo"]',
            "exp.toml: quick.per_env.grid-onepath.algos: lists happo, not in the grid's algos",
        ),
        (
            '[quick.per_env."grid-onepath"]\nseeds = [0, 5]',
            "exp.toml: quick.per_env.grid-onepath.seeds: lists 5, not in the grid's seeds",
        ),
        (
            '[quick.per_env."grid-onepath"]\nalgos = ["mapo"]',
            "exp.toml: quick.per_env.grid-onepath.algos: unknown algorithm 'mapo'",
        ),
    ],
)
def test_bad_per_env_tables_are_one_line_errors(tmp_path, per_env, expected):
    text = (
        BASE + per_env
        if not per_env.startswith("[quick]")
        else BASE.replace("steps = 1000", "steps = 1000\n" + per_env.split("\n", 1)[1])
    )
    with pytest.raises(ConfigError) as caught:
        load_spec(write(tmp_path, text), "quick")
    assert expected in str(caught.value) and "\n" not in str(caught.value)


def test_variants_are_canonicalised(tmp_path):
    spec = load_spec(
        write(tmp_path, BASE.replace("seeds = 2", 'seeds = [5]\nvariants = ["no-verify+no-finetune", "full"]')), "quick"
    )
    assert spec.axes.variants == ("no-finetune+no-verify", "full") and spec.axes.seeds == (5,)


def test_a_variant_keeps_its_constraint_set_suffix(tmp_path):
    spec = load_spec(
        write(
            tmp_path, BASE.replace("seeds = 2", 'seeds = [0]\nvariants = ["no-verify+no-finetune@rules", "full@rules"]')
        ),
        "quick",
    )
    assert spec.axes.variants == ("no-finetune+no-verify@rules", "full@rules")
    assert {run.config.cost_variant for run in plan_runs(spec)} == {"no-finetune+no-verify@rules", "full@rules"}


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (("title", "colour = 1\ntitle"), "exp.toml: colour: unknown key"),
        (('envs = ["grid-onepath"]', 'envs = ["grid-nowhere"]'), "exp.toml: grid.envs: unknown env id 'grid-nowhere'"),
        (('"small-mappo"', '"ppo"'), "exp.toml: grid.algos: unknown algorithm 'ppo'"),
        (("seeds = 2", "seeds = 2\nagents = [2]"), "exp.toml: grid.agents: unknown key"),
        (("steps = 1000", "steps = 1000\nstep = 5"), "exp.toml: quick.step: unknown key"),
        (("steps = 1000", "steps = 'many'"), "exp.toml: quick.steps: must be a whole number"),
        (("steps = 1000", ""), "exp.toml: quick.steps: is missing"),
        (("[quick]", "[train]\nlearning_rate = 1\n[quick]"), "exp.toml: train.learning_rate: unknown training option"),
        (("[quick]", "[train]\nseed = 1\n[quick]"), "exp.toml: train.seed: is set by the grid axis seeds"),
        (("[quick]", "[train]\nsteps = 1\n[quick]"), "exp.toml: train.steps: is set by the budget tables"),
        (("[quick]", "[train]\ngamma = 'high'\n[quick]"), "exp.toml: train.gamma: must be a number"),
        (("[quick]", "[train]\nvalue_norm = 1\n[quick]"), "exp.toml: train.value_norm: must be true or false"),
        (("seeds = 2", "seeds = [1, 1]"), "exp.toml: grid.seeds: lists 1 more than once"),
        (
            ("seeds = 2", 'seeds = 2\nvariants = ["no-thinking"]'),
            "exp.toml: grid.variants: unknown cost-model variant part 'no-thinking'",
        ),
        (
            ("seeds = 2", 'seeds = 2\nvariants = ["full@../up"]'),
            "exp.toml: grid.variants: '../up' cannot name a constraint set",
        ),
        (
            ("[quick]\nsteps = 1000", "[full]\nsteps = 1000"),
            "exp.toml has no 'quick' budget table (add a 'quick' table, or pass --budget full)",
        ),
        (("[grid]", "[grid\n"), "exp.toml is not valid TOML"),
        (("[quick]", "[full]\nstesp = 3\n[quick]"), "exp.toml: full.stesp: unknown key"),
    ],
)
def test_bad_specs_are_one_line_errors_naming_file_and_key(tmp_path, change, expected):
    path = write(tmp_path, BASE.replace(*change))
    with pytest.raises(ConfigError) as caught:
        load_spec(path, "quick")
    message = str(caught.value)
    assert expected in message and "\n" not in message


def test_unknown_budget_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="unknown budget 'huge'"):
        load_spec(write(tmp_path, BASE), "huge")
    with pytest.raises(ConfigError, match="sweep spec .* not found"):
        load_spec(tmp_path / "none.toml", "quick")


def test_options_spec_uses_the_same_checks():
    spec = spec_from_options(
        name="mine", envs=["grid-onepath"], algos=["mappo"], seeds=[0, 3], steps=2000, train={"num_envs": 4}
    )
    assert spec.axes.seeds == (0, 3) and spec.source == "options" and dict(spec.train) == {"num_envs": 4}
    with pytest.raises(ConfigError, match=r"options: options.algos: unknown algorithm 'x'"):
        spec_from_options(name="mine", envs=["grid-onepath"], algos=["x"], seeds=[0], steps=2000)
    with pytest.raises(ConfigError, match="not a plain folder name"):
        spec_from_options(name="../up", envs=["grid-onepath"], algos=["mappo"], seeds=[0], steps=2000)


def test_a_named_constraint_set_moves_every_variant_and_the_sweep_folder() -> None:
    spec = spec_from_options(
        name="mine", envs=["grid-onepath"], algos=["mappo"], seeds=[0], steps=1000, variants=["full", "no-verify"]
    )
    moved = for_constraint_set(spec, "rules")
    assert moved.axes.variants == ("full@rules", "no-verify@rules") and moved.name == "mine-rules"
    assert {run.config.cost_variant for run in plan_runs(moved)} == {"full@rules", "no-verify@rules"}
    assert for_constraint_set(spec, "rules", rename=False).name == "mine"
    assert spec_from_options(
        name="x",
        envs=["grid-onepath"],
        algos=["mappo"],
        seeds=[0],
        steps=1000,
        variants=["no-verify+no-finetune@rules"],
    ).axes.variants == ("no-finetune+no-verify@rules",)
