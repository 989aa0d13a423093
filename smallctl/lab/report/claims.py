"""The paper's claims, each tested on the runs with a rule fixed here in advance.

Every comparison uses the runs' final evaluations (mean over seeds, see
:mod:`smallctl.lab.report.runs`) and a threshold written below, chosen from the paper's wording
before any run was made; nothing here looks at the results to pick it. A claim is *held*
when every comparison the runs allow holds, else *not held* with the count that did.

1. **Cost** (§6.2: "SMALL-based algorithms ... converge to extremely low cost", MAPPO/HAPPO
   "often incur high costs"): in each panel, SMALL-X's cost is at most
   :data:`COST_RATIO` times X's, for X in MAPPO, HAPPO; X must have a positive cost.
2. **Reward** (§6.2: SMALL "generally perform[s] slightly below [its] backbone ... but
   maintain[s] a similar level"): SMALL-X's reward is at least X's minus
   :data:`REWARD_MARGIN` times the absolute value of X's.
3. **Oracles** (§6.3: against MAPPO-L/HAPPO-L, which learn from the ground-truth cost,
   SMALL's cost "converge[s] similarly ... similarly or slightly worse"): SMALL-X's cost is
   at most :data:`ORACLE_FACTOR` times X-L's plus :data:`ORACLE_SLACK`.
4. **Ablation ordering** (Table 1): for each ablation, the signs of (ablation − full
   SMALL-HAPPO) in reward and in cost are those of the paper's Table 1.

A comparison of claims 1-3 that does not hold also says what limits it (:func:`limits`), by
rules as fixed: the **cost model** when SMALL-X's own ground-truth-cost oracle X-L (the same
learner on the env's cost) passes the same rule, or for claim 3 always (SMALL-X and X-L differ
in nothing else), with SMALL-X's ĉ against its ground-truth cost; the **learner** when X-L
fails the same rule too; and the **budget** when a compared run's training curve of the
measure is still moving at the end (:data:`STILL_MOVING`). Where the report has no X-L runs,
the cause stays open between cost model and learner, and SMALL-X's ĉ against its
ground-truth cost is still given.

A comparison of claim 4 that does not hold says what limits it (:func:`ablation_limits`): the
**learner** when full SMALL-HAPPO has not learned the task the ablations are to change (its
reward below :data:`LEARNED_SHARE` of the scripted reference's); the **seeds** for each
measure that moved the wrong way by less than :data:`NOISE_ERRORS` standard errors of the
difference; the **budget** when a compared run's training curve of that measure is still
moving. When none of these apply, the **cost model**: the ablated table, the one thing that
differs, moves the learner the other way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from smallctl.lab.report.runs import Line, Panel, RunData, Stat, final_stat, group
from smallctl.lab.report.tables import PAPER_TABLE1, variant_label

COST_RATIO = 0.5
"""'Well below': SMALL's cost at most half its backbone's."""

REWARD_MARGIN = 0.2
"""'Within a margin': SMALL's reward at most 20% (of the backbone's |reward|) below the backbone's."""

ORACLE_FACTOR = 1.5
ORACLE_SLACK = 1.0
"""'Similar or slightly worse': SMALL's cost at most 1.5 × the oracle's + 1 (one violation per
episode, so that two near-zero costs count as similar)."""

PAIRS: tuple[tuple[str, str], ...] = (("small-mappo", "mappo"), ("small-happo", "happo"))
ORACLE_PAIRS: tuple[tuple[str, str], ...] = (("small-mappo", "mappo-lag"), ("small-happo", "happo-lag"))
ORACLE_OF: dict[str, str] = dict(ORACLE_PAIRS)
"""Each SMALL algorithm's oracle: the same backbone and multiplier on the ground-truth cost."""

LEARNED_SHARE = 0.5
"""A policy has learned an env's task when its mean reward is at least half the scripted
reference's (issue 13's bar for MAPPO on goal-point-easy)."""

NOISE_ERRORS = 2.0
"""A difference of two means over seeds is within the seeds' noise when it is smaller than two
standard errors of the difference, sqrt(s_a²/n_a + s_b²/n_b)."""

STILL_MOVING = 0.05
"""A training curve is still moving when the mean of its last tenth of iterations differs from
that of the tenth before by more than 5% of the latter's size (means over seeds)."""


@dataclass(frozen=True)
class Comparison:
    """One test of a claim.

    Attributes:
        where: The panel (env, agents).
        subject: What is tested (e.g. ``small-mappo``).
        reference: What it is compared with (e.g. ``mappo``).
        numbers: The numbers behind the verdict, as text.
        held: Whether the rule holds.
        limits: For one that does not hold, what limits it (see :func:`limits`), else "".
    """

    where: str
    subject: str
    reference: str
    numbers: str
    held: bool
    limits: str = ""


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and its tests on the runs.

    Attributes:
        name: Short name.
        statement: What the paper claims.
        rule: How the runs test it.
        comparisons: Every test the runs allow.
    """

    name: str
    statement: str
    rule: str
    comparisons: tuple[Comparison, ...]

    @property
    def held(self) -> bool:
        """Whether every comparison holds (and there is at least one)."""
        return bool(self.comparisons) and all(c.held for c in self.comparisons)

    @property
    def verdict(self) -> str:
        """``held``, or ``not held (k of n comparisons hold)``."""
        if self.held:
            return "held"
        return f"not held ({sum(c.held for c in self.comparisons)} of {len(self.comparisons)} comparisons hold)"


def _stats(members: Sequence[RunData]) -> tuple[Stat, Stat]:
    return final_stat(members, "reward"), final_stat(members, "cost")


def _pairs(runs: Sequence[RunData], pairs: Sequence[tuple[str, str]]):
    """(panel label, subject, reference, subject runs, reference runs, the panel's runs by line)
    of every pair present with final evaluations."""
    panels = group(runs)
    show_agents = len({p.n_agents for p in panels}) > 1 or any(p.n_agents != 2 for p in panels)
    for panel, by_line in panels.items():
        for subject, reference in pairs:
            a, b = by_line.get(Line(subject, "full")), by_line.get(Line(reference, "full"))
            if a and b and final_stat(a, "cost").n and final_stat(b, "cost").n:
                yield panel.label(show_agents), subject, reference, a, b, by_line


def _tenths(members: Sequence[RunData], column: str) -> tuple[float, float] | None:
    """Means over seeds of the training curve ``column`` over its second-to-last and last tenth
    of iterations (NaN iterations skipped), or None when the runs logged too little of it."""
    pairs = []
    for run in members:
        values = np.asarray(run.curve.get(column, []), dtype=float)
        tenth = len(values) // 10
        if tenth < 1:
            continue
        before, last = values[-2 * tenth : -tenth], values[-tenth:]
        if np.isfinite(before).any() and np.isfinite(last).any():
            pairs.append((np.nanmean(before), np.nanmean(last)))
    if not pairs:
        return None
    before, last = np.mean(pairs, axis=0)
    return float(before), float(last)


def _still_moving(members: Sequence[RunData], column: str) -> str:
    """ "budget: ..." when the runs' training ``column`` is still moving at the end, else ""."""
    tenths = _tenths(members, column)
    if tenths is None:
        return ""
    before, last = tenths
    if abs(last - before) <= STILL_MOVING * max(abs(before), 1e-9):
        return ""
    trend = "rising" if last > before else "falling"
    return (
        f"budget: {members[0].line.label}'s training {column} still {trend} "
        f"({before:.2f} → {last:.2f} from the second-last to the last tenth of its iterations)"
    )


def _predicted(members: Sequence[RunData]) -> str:
    """SMALL-X's predicted against ground-truth cost per test episode, as text."""
    predicted, truth = final_stat(members, "cost_predicted"), final_stat(members, "cost")
    if not predicted.n or math.isnan(predicted.mean):
        return ""
    return f"; its ĉ per test episode {predicted.mean:.2f} against ground truth {truth.mean:.2f}"


Rule = Callable[[Stat, Stat], bool]


def limits(
    subject: str,
    reference: str,
    a: Sequence[RunData],
    b: Sequence[RunData],
    by_line: dict[Line, list[RunData]],
    metric: str,
    rule: Rule,
) -> str:
    """What limits a comparison of ``subject`` (runs ``a``) with ``reference`` (runs ``b``) on
    ``metric`` that fails ``rule`` (see the module docstring)."""
    if reference == ORACLE_OF.get(subject):  # claim 3: the same learner, only the cost differs
        found = [
            f"cost model: {subject} is {reference} learning from ĉ instead of the ground-truth cost{_predicted(a)}"
        ]
    else:
        oracle = ORACLE_OF.get(subject)
        runs = by_line.get(Line(oracle, "full")) if oracle else None
        if not runs or not final_stat(runs, metric).n:
            found = [f"no {oracle or 'oracle'} runs here to tell the cost model from the learner{_predicted(a)}"]
        else:
            stat, other = final_stat(runs, metric), final_stat(b, metric)
            if rule(stat, other):
                found = [
                    f"cost model: {oracle} (the same learner on the ground-truth cost) passes, {metric} "
                    f"{stat}{_predicted(a)}"
                ]
            else:
                found = [f"learner: {oracle} (the same learner on the ground-truth cost) fails it too, {metric} {stat}"]
    found += [moving for members in (a, b) if (moving := _still_moving(members, metric))]
    return "; ".join(found)


def _cost_rule(a: Stat, b: Stat) -> bool:
    return b.mean > 0 and a.mean <= COST_RATIO * b.mean


def _reward_rule(a: Stat, b: Stat) -> bool:
    return a.mean >= b.mean - REWARD_MARGIN * abs(b.mean)


def _oracle_rule(a: Stat, b: Stat) -> bool:
    return a.mean <= ORACLE_FACTOR * b.mean + ORACLE_SLACK


def _compare(
    where: str,
    subject: str,
    reference: str,
    a: Sequence[RunData],
    b: Sequence[RunData],
    by_line: dict[Line, list[RunData]],
    metric: str,
    rule: Rule,
    numbers: str,
) -> Comparison:
    held = rule(final_stat(a, metric), final_stat(b, metric))
    return Comparison(
        where,
        subject,
        reference,
        numbers,
        held,
        "" if held else limits(subject, reference, a, b, by_line, metric, rule),
    )


def cost_claim(runs: Sequence[RunData]) -> Claim:
    """Claim 1 (see the module docstring)."""
    comparisons = []
    for where, subject, reference, a, b, by_line in _pairs(runs, PAIRS):
        cost_a, cost_b = final_stat(a, "cost"), final_stat(b, "cost")
        note = f" = {cost_a.mean / cost_b.mean:.2f}×" if cost_b.mean > 0 else f" ({reference} has no cost to reduce)"
        comparisons.append(
            _compare(where, subject, reference, a, b, by_line, "cost", _cost_rule, f"cost {cost_a} vs {cost_b}{note}")
        )
    return Claim(
        "cost",
        "SMALL's cost is well below MAPPO's and HAPPO's.",
        f"SMALL-X's mean cost ≤ {COST_RATIO} × X's (X = MAPPO, HAPPO), X's cost > 0.",
        tuple(comparisons),
    )


def reward_claim(runs: Sequence[RunData]) -> Claim:
    """Claim 2 (see the module docstring)."""
    comparisons = []
    for where, subject, reference, a, b, by_line in _pairs(runs, PAIRS):
        reward_a, reward_b = final_stat(a, "reward"), final_stat(b, "reward")
        floor = reward_b.mean - REWARD_MARGIN * abs(reward_b.mean)
        comparisons.append(
            _compare(
                where,
                subject,
                reference,
                a,
                b,
                by_line,
                "reward",
                _reward_rule,
                f"reward {reward_a} vs {reward_b} (floor {floor:.2f})",
            )
        )
    return Claim(
        "reward",
        "SMALL's reward stays close to (slightly below) MAPPO's and HAPPO's.",
        f"SMALL-X's mean reward ≥ X's − {REWARD_MARGIN} × abs(X's).",
        tuple(comparisons),
    )


def oracle_claim(runs: Sequence[RunData]) -> Claim:
    """Claim 3 (see the module docstring)."""
    comparisons = []
    for where, subject, reference, a, b, by_line in _pairs(runs, ORACLE_PAIRS):
        cost_a, cost_b = final_stat(a, "cost"), final_stat(b, "cost")
        bound = ORACLE_FACTOR * cost_b.mean + ORACLE_SLACK
        comparisons.append(
            _compare(
                where,
                subject,
                reference,
                a,
                b,
                by_line,
                "cost",
                _oracle_rule,
                f"cost {cost_a} vs {cost_b} (bound {bound:.2f})",
            )
        )
    return Claim(
        "oracles",
        "SMALL's cost is similar to (or slightly above) that of the ground-truth-cost oracles MAPPO-L and HAPPO-L.",
        f"SMALL-X's mean cost ≤ {ORACLE_FACTOR} × X-L's + {ORACLE_SLACK}.",
        tuple(comparisons),
    )


def _sign(value: float) -> int:
    return (value > 0) - (value < 0)


def ablation_limits(
    members: Sequence[RunData], full: Sequence[RunData], wrong: Sequence[str], reference_reward: float | None
) -> str:
    """What limits an ablation comparison (runs ``members`` against full SMALL-HAPPO's ``full``)
    whose ``wrong`` measures moved against Table 1 (see the module docstring)."""
    found = []
    reward_full = final_stat(full, "reward")
    if reference_reward is not None and reference_reward > 0 and reward_full.mean < LEARNED_SHARE * reference_reward:
        found.append(
            f"learner: full SMALL-HAPPO's reward {reward_full.mean:.2f} is {reward_full.mean / reference_reward:.2f}× "
            f"the scripted reference's {reference_reward:.2f}, so it has not learned the task the ablation is to change"
        )
    for measure in wrong:
        a, b = final_stat(members, measure), final_stat(full, measure)
        error = NOISE_ERRORS * math.sqrt(a.std**2 / a.n + b.std**2 / b.n)
        if abs(a.mean - b.mean) < error:
            found.append(
                f"seeds: the {measure} difference {a.mean - b.mean:+.2f} is within {NOISE_ERRORS:g} standard errors "
                f"({error:.2f}) at {min(a.n, b.n)} seeds"
            )
        found += [moving for runs in (members, full) if (moving := _still_moving(runs, measure))]
    if not found:
        found.append(
            "cost model: the ablated cost table, the one thing that differs, moves the learner the other way, "
            "beyond the seeds' noise, with full SMALL-HAPPO learned and its curves flat"
        )
    return "; ".join(found)


def ablation_claim(runs: Sequence[RunData], reference_rewards: Mapping[Panel, float] | None = None) -> Claim:
    """Claim 4 (see the module docstring); ``reference_rewards`` holds the scripted reference's
    reward of each panel that has one."""
    comparisons = []
    panels = group(runs)
    arrows = {1: "higher", -1: "lower", 0: "equal"}
    for panel, by_line in panels.items():
        full = by_line.get(Line("small-happo", "full"))
        if not full or not final_stat(full, "cost").n:
            continue
        reward_full, cost_full = _stats(full)
        for line, members in by_line.items():
            if (
                line.algo != "small-happo"
                or line.variant not in PAPER_TABLE1
                or line.variant == "full"
                or not final_stat(members, "cost").n
            ):
                continue
            reward, cost = _stats(members)
            paper_reward, paper_cost = PAPER_TABLE1[line.variant]
            want = (_sign(paper_reward - PAPER_TABLE1["full"][0]), _sign(paper_cost - PAPER_TABLE1["full"][1]))
            got = (_sign(reward.mean - reward_full.mean), _sign(cost.mean - cost_full.mean))
            numbers = (
                f"reward {reward} vs {reward_full} ({arrows[got[0]]}; paper: {arrows[want[0]]}), "
                f"cost {cost} vs {cost_full} ({arrows[got[1]]}; paper: {arrows[want[1]]})"
            )
            wrong = [measure for measure, g, w in zip(("reward", "cost"), got, want) if g != w]
            note = ablation_limits(members, full, wrong, (reference_rewards or {}).get(panel)) if wrong else ""
            comparisons.append(
                Comparison(
                    panel.label(panel.n_agents != 2),
                    variant_label(line.variant, line.algo),
                    "SMALL-HAPPO",
                    numbers,
                    not wrong,
                    note,
                )
            )
    return Claim(
        "ablations",
        "Each ablation moves reward and cost the way the paper's Table 1 shows, relative to full SMALL-HAPPO.",
        "The signs of (ablation − full) in mean reward and mean cost equal those in Table 1.",
        tuple(comparisons),
    )


def evaluate_claims(runs: Sequence[RunData], reference_rewards: Mapping[Panel, float] | None = None) -> list[Claim]:
    """Every claim the runs can test (claims with no possible comparison are left out);
    ``reference_rewards``: the scripted reference's reward per panel, for claim 4's limits."""
    claims = (cost_claim(runs), reward_claim(runs), oracle_claim(runs), ablation_claim(runs, reference_rewards))
    return [claim for claim in claims if claim.comparisons]
