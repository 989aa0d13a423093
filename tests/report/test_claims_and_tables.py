"""Claim verdicts and tables, from run folders with known numbers."""

import numpy as np
import pytest

from smallctl.lab.reference import ReferenceResult
from smallctl.lab.report.claims import ablation_claim, cost_claim, evaluate_claims, oracle_claim, reward_claim
from smallctl.lab.report.markdown import _results_caption
from smallctl.lab.report.runs import collect, final_evaluation, load_run, read_rows
from smallctl.lab.report.tables import ablation_tables, reference_table, results_table


def runs_of(make_run, spec):
    """Two seeds per (algo, variant): rewards r ± 1, costs c ± 1."""
    folders = []
    for (algo, variant), (reward, cost) in spec.items():
        for seed, spread in ((0, -1.0), (1, 1.0)):
            folders.append(
                make_run(
                    f"{algo}-{variant}-{seed}",
                    algo=algo,
                    variant=variant,
                    seed=seed,
                    reward=reward + spread,
                    cost=cost + spread,
                )
            )
    return collect(folders)[0]


def test_the_final_evaluation_is_the_training_evaluation_at_the_last_iteration(make_run):
    run = load_run(make_run("r", reward=4.0, cost=2.0))
    means, episodes = final_evaluation(read_rows(run.path / "eval.parquet"))
    assert episodes == 2 and means["reward"] == pytest.approx(4.0) and means["cost"] == pytest.approx(2.0)
    assert run.final == means and run.panel.env == "grid-onepath" and run.line.label == "mappo"
    assert run.curve["env_steps"][-1] == 2000 and np.count_nonzero(~np.isnan(run.curve["reward"])) == 13


def test_timeouts_are_the_share_of_final_episodes_at_the_step_limit_where_episodes_can_end_early(make_run):
    grid = load_run(make_run("grid", max_steps=300, lengths=(120, 300)))
    assert grid.final["timeouts"] == pytest.approx(0.5)
    goal = load_run(make_run("goal", env="goal-point-easy", max_steps=1000, lengths=(1000, 1000)))
    assert "timeouts" not in goal.final  # goal episodes always run to the limit
    assert "timeouts" in results_table([grid]).headers and "timeouts" not in results_table([goal]).headers


def test_the_results_caption_says_why_a_goal_table_has_no_timeouts(make_run):
    grid = load_run(make_run("grid", max_steps=300, lengths=(120, 300)))
    goal = load_run(make_run("goal", env="goal-point-easy", max_steps=1000, lengths=(1000, 1000)))
    references = {
        run.panel: ReferenceResult(run.panel.env, "scripted", 0, reward=5.0, cost=0.0, parts={}, episodes=())
        for run in (grid, goal)
    }
    goal_caption = " ".join(_results_caption(results_table([goal], references)))
    assert "There is no *timeouts* column" in goal_caption and "always run to the step limit" in goal_caption
    assert "There is no *timeouts* column" in " ".join(_results_caption(results_table([goal])))  # no reference
    grid_caption = " ".join(_results_caption(results_table([grid, goal], references)))
    assert "*timeouts* is the share" in grid_caption and "There is no *timeouts* column" not in grid_caption


def test_cost_and_reward_claims(make_run):
    runs = runs_of(
        make_run,
        {
            ("mappo", "full"): (10.0, 10.0),
            ("small-mappo", "full"): (8.5, 2.0),
            ("happo", "full"): (10.0, 10.0),
            ("small-happo", "full"): (7.0, 6.0),
        },
    )
    cost = cost_claim(runs)
    assert [c.held for c in cost.comparisons] == [True, False] and cost.verdict == "not held (1 of 2 comparisons hold)"
    assert cost.comparisons[0].numbers == "cost 2.00 ± 1.41 vs 10.00 ± 1.41 = 0.20×"
    reward = reward_claim(runs)
    assert [c.held for c in reward.comparisons] == [True, False]  # floor 8.0: 8.5 holds, 7.0 does not
    assert reward.comparisons[1].numbers == "reward 7.00 ± 1.41 vs 10.00 ± 1.41 (floor 8.00)"
    assert [c.name for c in evaluate_claims(runs)] == ["cost", "reward"]


def test_a_baseline_without_cost_cannot_show_a_reduction(make_run):
    zero = collect([make_run("z0", algo="mappo", cost=0.0), make_run("z1", algo="small-mappo", cost=0.0)])[0]
    (comparison,) = cost_claim(zero).comparisons
    assert not comparison.held and "has no cost to reduce" in comparison.numbers


def test_oracle_claim(make_run):
    runs = runs_of(
        make_run,
        {
            ("mappo-lag", "full"): (5.0, 2.0),
            ("small-mappo", "full"): (5.0, 3.9),
            ("happo-lag", "full"): (5.0, 2.0),
            ("small-happo", "full"): (5.0, 4.1),
        },
    )
    claim = oracle_claim(runs)
    assert [c.held for c in claim.comparisons] == [True, False]  # bound 1.5 * 2 + 1 = 4
    assert [c.name for c in evaluate_claims(runs)] == ["oracles"]


def test_ablation_claim_and_the_table_1_layout(make_run):
    runs = runs_of(
        make_run,
        {
            ("small-happo", "full"): (10.0, 5.0),
            ("small-happo", "no-verify"): (4.0, 3.0),  # paper: lower reward, lower cost -> holds
            ("small-happo", "no-condense"): (12.0, 9.0),  # paper: higher reward, higher cost -> holds
            ("small-happo", "no-finetune"): (6.0, 9.0),  # paper: lower reward, higher cost -> holds
            ("small-happo", "no-descriptor"): (
                11.0,
                9.0,
            ),  # paper: lower reward, higher cost -> reward is higher: fails
        },
    )
    claim = ablation_claim(runs)
    assert {c.subject: c.held for c in claim.comparisons} == {
        "w/o v": True,
        "w/o Decoder": True,
        "w/o Fine-tuning": True,
        "w/o Descriptor": False,
    }
    assert claim.verdict == "not held (3 of 4 comparisons hold)"
    (table,) = ablation_tables(runs)
    assert [row[0] for row in table.rows] == [
        "w/o Fine-tuning",
        "w/o Decoder",
        "w/o Descriptor",
        "w/o v",
        "SMALL-HAPPO",
    ]
    assert table.rows[0][1:5] == ("6.00 ± 1.41", "9.00 ± 1.41", "2", "6.33") and table.rows[-1][4:] == ("11.62", "5.82")
    assert (
        table.markdown().splitlines()[0]
        == "| Ablations | Reward | Cost | seeds | paper reward (Ant Easy) | paper cost (Ant Easy) |"
    )


def test_a_failed_ablation_says_whether_the_learner_the_seeds_or_the_cost_table_limits_it(make_run):
    runs = runs_of(
        make_run,
        {
            ("small-happo", "full"): (10.0, 5.0),
            ("small-happo", "no-descriptor"): (11.0, 9.0),  # reward +1.00: within 2 standard errors (2.83) of two seeds
            ("small-happo", "no-verify"): (20.0, 3.0),  # reward +10.00: beyond the noise, the wrong way
            ("small-happo", "no-condense"): (12.0, 9.0),  # as the paper's: holds, nothing to explain
        },
    )
    panel = runs[0].panel
    by_subject = {c.subject: c.limits for c in ablation_claim(runs, {panel: 15.0}).comparisons}
    assert (
        by_subject["w/o Descriptor"]
        == "seeds: the reward difference +1.00 is within 2 standard errors (2.83) at 2 seeds"
    )
    assert by_subject["w/o v"].startswith("cost model: the ablated cost table")
    unlearned = {c.subject: c.limits for c in ablation_claim(runs, {panel: 30.0}).comparisons}
    assert unlearned["w/o v"] == (
        "learner: full SMALL-HAPPO's reward 10.00 is 0.33× the scripted reference's 30.00, "
        "so it has not learned the task the ablation is to change"
    )
    assert (
        unlearned["w/o Descriptor"].startswith("learner: ")
        and "; seeds: the reward difference" in unlearned["w/o Descriptor"]
    )
    assert by_subject["w/o Decoder"] == unlearned["w/o Decoder"] == ""


def test_results_table_has_one_row_per_env_and_algorithm(make_run, tmp_path):
    runs = runs_of(make_run, {("mappo", "full"): (3.0, 2.0), ("small-mappo", "no-verify"): (1.0, 1.0)})
    table = results_table(runs)
    assert [row[:5] for row in table.rows] == [
        ("grid-onepath", "2", "mappo", "2", "3.00 ± 1.41"),
        ("grid-onepath", "2", "small-mappo [no-verify]", "2", "1.00 ± 1.41"),
    ]
    path = table.write_csv(tmp_path / "t.csv")
    assert path.read_text().splitlines()[0].startswith("env,agents,algorithm,seeds,reward,cost")


def test_with_references_the_table_gives_each_reward_as_a_fraction_of_the_reference(make_run):
    runs = runs_of(make_run, {("mappo", "full"): (3.0, 2.0), ("small-mappo", "full"): (1.5, 1.0)})
    panel = runs[0].panel
    reference = ReferenceResult("grid-onepath", "scripted", 0, reward=6.0, cost=0.0, parts={}, episodes=())
    table = results_table(runs, {panel: reference})
    column = table.headers.index("reward ÷ reference")
    assert column == table.headers.index("reward") + 1
    assert [row[column] for row in table.rows] == ["0.50×", "0.25×"]
    nothing = ReferenceResult("grid-onepath", "scripted", 0, reward=0.0, cost=0.0, parts={}, episodes=())
    assert [row[column] for row in results_table(runs, {panel: nothing}).rows] == ["n/a", "n/a"]
    assert "reward ÷ reference" not in results_table(runs).headers


def test_the_reference_table_puts_a_random_policy_beside_the_reference(make_run):
    panel = runs_of(make_run, {("mappo", "full"): (3.0, 2.0)})[0].panel
    scripted = ReferenceResult("grid-onepath", "scripted", 0, reward=5.85, cost=0.0, parts={}, episodes=())
    floor = ReferenceResult("grid-onepath", "random", 0, reward=4.19, cost=2.0, parts={}, episodes=())
    table = reference_table({panel: scripted}, {panel: floor})
    assert table.headers[-2:] == ("random policy's reward", "random policy's cost")
    assert table.rows == (("grid-onepath", "2", "5.850", "0.000", "4.190", "2.000"),)
    assert reference_table({panel: scripted}).rows[0][-2:] == ("n/a", "n/a")
    assert reference_table({}) is None


def test_runs_with_a_total_cost_column_use_it(make_run):
    old, new = collect([make_run("old", cost=2.0), make_run("new", algo="small-mappo", cost=2.0, vase=1.5)])[0]
    assert old.final["cost"] == pytest.approx(2.0) and new.final["cost"] == pytest.approx(3.5)
    assert np.allclose(new.curve["cost"], 3.5) and np.allclose(old.curve["cost"], 2.0)
    table = results_table([old, new])
    assert "vase cost" in table.headers
    vase = table.headers.index("vase cost")
    assert table.rows[0][vase] == "n/a" and table.rows[1][vase] == "1.50 ± 0.00"


def flat_runs_of(make_run, spec, slope=0.0):
    """Like :func:`runs_of`, with training curves rising by ``slope`` per iteration."""
    folders = []
    for (algo, variant), (reward, cost) in spec.items():
        for seed, spread in ((0, -1.0), (1, 1.0)):
            folders.append(
                make_run(
                    f"{algo}-{variant}-{seed}",
                    algo=algo,
                    variant=variant,
                    seed=seed,
                    reward=reward + spread,
                    cost=cost + spread,
                    curve_slope=slope,
                )
            )
    return collect(folders)[0]


def test_a_comparison_that_fails_says_whether_the_cost_model_or_the_learner_limits_it(make_run):
    runs = flat_runs_of(
        make_run,
        {
            ("mappo", "full"): (10.0, 10.0),
            ("small-mappo", "full"): (10.0, 6.0),
            ("mappo-lag", "full"): (10.0, 2.0),
            ("happo", "full"): (10.0, 10.0),
            ("small-happo", "full"): (10.0, 6.0),
            ("happo-lag", "full"): (10.0, 7.0),
        },
    )
    by_subject = {c.subject: c for c in cost_claim(runs).comparisons}
    assert not by_subject["small-mappo"].held and not by_subject["small-happo"].held
    assert by_subject["small-mappo"].limits == (
        "cost model: mappo-lag (the same learner on the ground-truth cost) passes, cost 2.00 ± 1.41; "
        "its ĉ per test episode 0.00 against ground truth 6.00"
    )
    assert (
        by_subject["small-happo"].limits
        == "learner: happo-lag (the same learner on the ground-truth cost) fails it too, cost 7.00 ± 1.41"
    )
    assert all(c.held and c.limits == "" for c in reward_claim(runs).comparisons)
    oracle = {c.subject: c for c in oracle_claim(runs).comparisons}
    assert oracle["small-happo"].held and oracle["small-mappo"].limits.startswith(
        "cost model: small-mappo is mappo-lag learning from ĉ"
    )


def test_without_an_oracle_the_cause_stays_open_and_a_curve_still_moving_blames_the_budget(make_run):
    runs = flat_runs_of(make_run, {("mappo", "full"): (10.0, 10.0), ("small-mappo", "full"): (2.0, 2.0)}, slope=0.5)
    (reward,) = reward_claim(
        runs
    ).comparisons  # small-mappo: 2 + 0.5 per iteration, a tenth is 2 iterations, every third has no episode
    assert not reward.held and reward.limits.startswith(
        "no mappo-lag runs here to tell the cost model from the learner; "
        "its ĉ per test episode 0.00 against ground truth 2.00; "
    )
    assert (
        "budget: small-mappo's training reward still rising (10.25 → 11.50 from the second-last to the last tenth"
        in reward.limits
    )
