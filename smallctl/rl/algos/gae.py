"""Generalised advantage estimation with terminations and truncations told apart."""

from __future__ import annotations

import torch


def gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    terminated: torch.Tensor,
    ended: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Advantages and value targets of one rollout, per time step ``t`` (dimension 0).

    delta_t = r_t + gamma * (1 - terminated_t) * next_values_t - values_t
    A_t     = delta_t + gamma * lam * (1 - ended_t) * A_{t+1}

    Args:
        rewards: [T, ...] reward of each step.
        values: [T, ...] V(s_t), the critic's (denormalised) prediction for the state the
            step started from.
        next_values: [T, ...] V(s_{t+1}) of the state the step ended in: the next step's
            ``values`` within an episode, V(s_T) of the episode's final state where it was
            truncated, and V of the state after the last step at t = T - 1.
        terminated: [T, ...] the step ended the episode for good: nothing to bootstrap.
        ended: [T, ...] the step ended the episode (terminated or truncated): the advantage
            recursion stops there. A truncated step still bootstraps from ``next_values``.
        gamma: Discount factor.
        lam: GAE lambda.

    Returns:
        ``(advantages, returns)``, both shaped like ``rewards``; ``returns = advantages + values``.
    """
    not_terminated = 1.0 - terminated.to(values.dtype)
    not_ended = 1.0 - ended.to(values.dtype)
    deltas = rewards + gamma * not_terminated * next_values - values
    advantages = torch.empty_like(values)
    running = torch.zeros_like(values[0])
    for t in range(values.shape[0] - 1, -1, -1):
        running = deltas[t] + gamma * lam * not_ended[t] * running
        advantages[t] = running
    return advantages, advantages + values
