"""Expanding a spec into runs: every combination once, seed-major, with keys that depend on the config only."""

import subprocess
import sys
from dataclasses import replace

from smallctl.lab.sweep.plan import plan_runs, run_key
from smallctl.lab.sweep.spec import EnvBudget, spec_from_options


def spec(**train):
    return spec_from_options(
        name="s",
        envs=["grid-onepath", "grid-random"],
        algos=["mappo", "small-happo"],
        seeds=[0, 1],
        variants=["full", "no-verify"],
        steps=5000,
        train=train,
    )


def test_every_combination_once_seed_major():
    runs = plan_runs(spec())
    assert len(runs) == 16 and len({r.key for r in runs}) == 16
    assert [r.seed for r in runs] == [0] * 8 + [1] * 8
    first = runs[0]
    assert (first.env, first.algo, first.variant, first.n_agents, first.seed) == ("grid-onepath", "mappo", "full", 2, 0)
    assert first.config.steps == 5000 and first.config.cost_variant == "full"
    assert (
        first.key.startswith("grid-onepath__mappo__full__n2__s0__")
        and first.label == "grid-onepath__mappo__full__n2__s0"
    )


def test_keys_are_stable_across_processes_and_follow_the_config():
    runs = plan_runs(spec())
    code = (
        "from smallctl.lab.sweep.plan import plan_runs; from smallctl.lab.sweep.spec import spec_from_options as s;"
        "print(' '.join(r.key for r in plan_runs(s(name='s', envs=['grid-onepath', 'grid-random'], algos=['mappo', "
        "'small-happo'],"
        " seeds=[0, 1], variants=['full', 'no-verify'], steps=5000))))"
    )
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert other == [r.key for r in runs]
    changed = plan_runs(spec(gamma=0.9))
    assert all(a.key != b.key for a, b in zip(runs, changed))
    # execution-only settings do not change what a run learns, so they keep its key
    assert [r.key for r in plan_runs(spec(torch_threads=2, checkpoint_interval=5.0))] == [r.key for r in runs]
    assert run_key(replace(runs[0].config, steps=6000)) != runs[0].key


def test_a_per_env_budget_reaches_only_that_envs_runs():
    shared = spec(gamma=0.9)
    own = replace(shared, per_env={"grid-random": EnvBudget(steps=7000, train={"gamma": 0.99})})
    for before, after in zip(plan_runs(shared), plan_runs(own)):
        if after.env == "grid-random":
            assert (after.config.steps, after.config.gamma) == (7000, 0.99) and after.key != before.key
        else:
            assert after.config == before.config and after.key == before.key


def test_a_per_env_narrowing_drops_only_that_envs_other_runs():
    shared = spec()
    narrowed = replace(shared, per_env={"grid-random": EnvBudget(steps=None, algos=("small-happo",), seeds=(1,))})
    kept = plan_runs(narrowed)
    expected = [r for r in plan_runs(shared) if r.env == "grid-onepath" or (r.algo == "small-happo" and r.seed == 1)]
    assert [r.key for r in kept] == [r.key for r in expected] and len(kept) == 8 + 2
