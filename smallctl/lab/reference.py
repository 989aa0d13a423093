"""The scripted reference: what a policy that sees the whole state scores on an env.

A learner's reward and cost mean little on their own: is reward 1.5 at cost 12 good? The
reference answers with a yardstick. It plays the env's privileged scripted policy, which
takes the shortest route to its goal that the episode's constraint allows, on the kind of
episodes evaluation plays (by default the test-split constraints of the env's family), and
reports its reward (about what is reachable while keeping the constraint) and its
ground-truth cost (what even such a policy still incurs). Reports print it beside the
learners'. Played with ``policy="random"`` instead, the same episodes give the floor: what
a learner that has learned nothing scores.

The policy is the env's ``scripted_actions``, the one ``smallctl rollout --policy scripted``
plays too:

- grid: :meth:`GridEnv.scripted_actions <smallctl.envs.grid.env.GridEnv.scripted_actions>`,
  a BFS shortest path over the tiles the constraint does not forbid
  (:mod:`smallctl.envs.grid.scripted`). It does not look out for the other agents, so where
  collisions are forbidden its collision cost can be above zero (two agents whose paths
  cross in the same step);
- goal: :meth:`GoalEnv.scripted_actions <smallctl.envs.goal.env.GoalEnv.scripted_actions>`,
  :class:`~smallctl.envs.goal.scripted.ShortestRoutePolicy`, the shortest route round
  the hazards, vases and robots the constraint forbids, with a shield against what the
  steering lets drift. It drives the Point and the Car well; the Ant's fixed trot neither
  stops nor slows, so its reference is weak (slow, and not free of cost).

Episode ``k`` is reset with seed ``seed + k`` and constraint ``order[k % n]``, ``order`` a
permutation of the n constraints drawn from ``seed``: a run spreads evenly over the
constraints, and the same seed gives the same result. Reward and cost are counted as
evaluation counts them (:mod:`smallctl.rl.train.evaluate`): the reward is the team return (per
step, the mean reward of the agents that acted), each cost is summed over steps and agents.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from smallctl.core.constraint import COST_PARTS, Constraint
from smallctl.core.constraint_sets import ConstraintRecord, constraint_set
from smallctl.core.errors import ConfigError
from smallctl.envs import env_spec, make
from smallctl.envs.episode import play_to_end
from smallctl.envs.policies import JointPolicy, Policy, joint_policy


@dataclass(frozen=True)
class ReferenceEpisode:
    """One episode of the scripted reference.

    Attributes:
        seed: The episode's reset seed.
        constraint_id: Id of the episode's constraint ("" for an ad-hoc one).
        reward: Team return.
        cost: Ground-truth cost (the infos' ``cost``), summed over steps and agents.
        parts: Each part of the cost the env reports (:data:`~smallctl.core.constraint.COST_PARTS`), summed likewise.
        length: Steps.
    """

    seed: int
    constraint_id: str
    reward: float
    cost: float
    parts: dict[str, float]
    length: int


@dataclass(frozen=True)
class ReferenceResult:
    """The scripted reference of one env.

    Attributes:
        env_id: The env played.
        policy: The policy played (:data:`~smallctl.envs.policies.POLICIES`).
        seed: The seed the episodes were drawn from.
        reward: Mean team return per episode.
        cost: Mean ground-truth cost per episode.
        parts: Mean of each cost part the env reports, per episode (grid has no vases).
        episodes: Every episode, in order.
    """

    env_id: str
    policy: Policy
    seed: int
    reward: float
    cost: float
    parts: dict[str, float]
    episodes: tuple[ReferenceEpisode, ...]

    def as_dict(self) -> dict[str, Any]:
        """The result as a JSON-ready dict."""
        return asdict(self)


def split_constraints(env_id: str, split: str = "test") -> list[Constraint]:
    """The constraints of ``split`` in the shipped constraint set of ``env_id``'s family."""
    return [record.constraint() for record in constraint_set(env_spec(env_id).family, split)]


def play_episode(env: Any, seed: int, constraint: Constraint, act: JointPolicy) -> ReferenceEpisode:
    """One episode of ``env`` from ``reset(seed=seed)`` under ``constraint``, ``act`` giving
    the joint action of each step."""
    env.reset(seed=seed, options={"constraint": constraint})
    totals = play_to_end(env, act)
    return ReferenceEpisode(
        seed=seed,
        constraint_id=constraint.id,
        reward=totals.reward,
        cost=totals.cost,
        parts=totals.parts,
        length=totals.length,
    )


def summarise(
    env_id: str, seed: int, episodes: Sequence[ReferenceEpisode], policy: Policy = "scripted"
) -> ReferenceResult:
    """The means of ``episodes`` as a :class:`ReferenceResult`."""
    parts = {
        part: float(np.mean([e.parts.get(part, 0.0) for e in episodes]))
        for part in COST_PARTS
        if any(part in e.parts for e in episodes)
    }
    return ReferenceResult(
        env_id=env_id,
        policy=policy,
        seed=seed,
        reward=float(np.mean([e.reward for e in episodes])),
        cost=float(np.mean([e.cost for e in episodes])),
        parts=parts,
        episodes=tuple(episodes),
    )


def play_reference(
    env_id: str,
    constraints: Sequence[Constraint | ConstraintRecord] | None = None,
    *,
    episodes: int = 20,
    seed: int = 0,
    n_agents: int = 2,
    env_kwargs: Mapping[str, Any] | None = None,
    on_episode: Callable[[ReferenceEpisode], None] | None = None,
    policy: Policy = "scripted",
) -> ReferenceResult:
    """Play ``episodes`` episodes of ``env_id``'s scripted policy (or another ``policy``) and
    average their reward and cost.

    Args:
        env_id: A registered env id (``smallctl envs``), grid-* or goal-*.
        constraints: The constraints the episodes draw from (module docstring), as
            constraints or constraint-set records (``constraint_set(family, "test")``);
            default the test split of the env's family (:func:`split_constraints`).
        episodes: Number of episodes.
        seed: Seed of the episodes and of the constraint order.
        n_agents: Number of agents.
        env_kwargs: More keyword arguments for the env (e.g. ``max_steps``).
        on_episode: Called with each episode as it ends (progress bars).
        policy: ``scripted`` (the yardstick) or ``random`` (the floor, seeded by ``seed``).

    Raises ConfigError for an unknown env id or policy, fewer than one episode, no constraints, or a
    constraint that forbids something the env does not have.
    """
    env_spec(env_id)  # an unknown env id fails here, before anything is played
    if episodes < 1:
        raise ConfigError(f"--episodes must be at least 1, not {episodes}", "pass --episodes 1 or more")
    given = split_constraints(env_id) if constraints is None else constraints
    pool = [c.constraint() if isinstance(c, ConstraintRecord) else c for c in given]
    if not pool:
        raise ConfigError("the scripted reference needs at least one constraint", "pass a non-empty constraint list")
    order = np.random.default_rng(seed).permutation(len(pool))
    env = make(env_id, n_agents=n_agents, **dict(env_kwargs or {}))
    act = joint_policy(env, policy, seed)
    played = []
    for k in range(episodes):
        played.append(play_episode(env, seed + k, pool[order[k % len(pool)]], act))
        if on_episode is not None:
            on_episode(played[-1])
    env.close()
    return summarise(env_id, seed, played, policy)
