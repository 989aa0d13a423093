"""One episode of a PettingZoo ParallelEnv played by a joint policy, totalled.

The scripted reference (:mod:`smallctl.lab.reference`) and ``smallctl rollout``
(:mod:`smallctl.app.rollout`) both play hand-made policies
(:mod:`smallctl.envs.policies`) and count an episode the way evaluation counts it
(:mod:`smallctl.rl.train.evaluate`): the reward is the team return (per step, the mean reward
of the agents that acted, summed over steps) and each cost is summed over steps and agents.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smallctl.envs.policies import JointPolicy

StepHook = Callable[[dict[str, dict[str, Any]]], None]
"""Called after each step with that step's infos (one dict per agent that acted)."""


@dataclass
class EpisodeTotals:
    """Totals of one episode.

    Attributes:
        reward: The team return.
        costs: The ground-truth ``cost`` and each part the env reports (the infos' keys that
            start with ``cost_``), each summed over steps and agents.
        length: Steps until no agent was live.
    """

    reward: float = 0.0
    costs: dict[str, float] = field(default_factory=dict)
    length: int = 0

    @property
    def cost(self) -> float:
        """The ground-truth cost (0 for an env that reports none)."""
        return self.costs.get("cost", 0.0)

    @property
    def parts(self) -> dict[str, float]:
        """Each cost part the env reported, without the total."""
        return {key: value for key, value in self.costs.items() if key != "cost"}


def play_to_end(env: Any, act: JointPolicy, on_step: StepHook | None = None) -> EpisodeTotals:
    """Step ``env``, already reset, with ``act``'s joint actions until no agent is live."""
    totals = EpisodeTotals()
    costs: dict[str, float] = defaultdict(float)
    while env.agents:
        _, rewards, _, _, infos = env.step(act())
        totals.reward += float(np.mean(list(rewards.values()))) if rewards else 0.0
        for info in infos.values():
            for key, value in info.items():
                if key == "cost" or key.startswith("cost_"):
                    costs[key] += float(value)
        totals.length += 1
        if on_step is not None:
            on_step(infos)
    totals.costs = dict(costs)
    return totals
