"""The Lagrangian parts of MAPPO-L, HAPPO-L and SMALL: the actor advantage and the λ update.

The policy ascends the Lagrangian J_r - Σ_i λ_i (J_c^i - d) and each multiplier descends it.
Two pure functions, used once per iteration by :class:`smallctl.rl.algos.base.PPOLearner`:

* :func:`actor_advantage`: agent i's advantage A^i from the team reward advantage A_r and its
  cost advantage A_c^i, in one of three forms (``cost_adv_norm``),

      combined (the paper preset):  A^i = N(A_r - λ_i A_c^i)
      center:                       A^i = N(A_r) - λ_i (A_c^i - mean A_c^i)
      standard:                     A^i = N(A_r) - λ_i N(A_c^i)

  then divided by (1 + λ_i) if ``penalty_scaling``. N normalises to mean 0 and standard
  deviation 1 over the active agents (over each agent's own samples for A_c^i).

  Combined, the penalty's weight is λ_i std(A_c^i) / std(A_r): on LaMaSafe-Grid, where a cost
  comes every step on a forbidden tile and the reward once per ball, it starts at 3-5 times
  the reward's and the policy learns to stop moving. Standardised (SafePO's and MACPO's
  MAPPO-L), it is λ_i whatever the sizes, but a nearly safe policy's rare costs are scaled up
  to unit size, noise included. Centred (OmniSafe's PPO-Lag), the penalty keeps the cost's
  units against a unit reward term, so it fades as the policy's costs do, and λ_i, driven by
  the budget, brings it back when they return. The division by 1 + λ_i keeps the policy step
  bounded however large λ_i grows.
* :func:`adam_lagrange_update` (``lambda_update adam``, the default): gradient ascent of
  λ_i on the Lagrangian with Adam, as SafePO's and OmniSafe's PPO-Lag do. The loss
  -λ_i (J_c^i - d) has the gradient -(J_c^i - d); Adam divides the step by the running root
  mean square of that error, so λ_i moves by about ``lambda_lr`` per update whatever the
  cost's scale (ground-truth violations, ĉ, a 300-step or a 1000-step episode), and by less
  as the error shrinks against its history. λ_i is projected into [0, λ_max] after each step.
* :func:`pid_lagrange_update` (``lambda_update pid``): the PID Lagrangian of Stooke, Achiam & Abbeel (2020),

      e_i = J_c^i - d                          (this iteration's episodes minus the budget)
      I_i <- clip(I_i + K_i e_i, 0, λ_max)
      λ_i  = clip(I_i + K_p e_i + K_d max(0, J_c^i - J_c^i,prev), 0, λ_max)

  With K_p = K_d = 0 and I_i = λ_i it is the paper's projected gradient ascent
  λ_i <- max(0, λ_i + α_λ (J_c^i - d)) (:func:`lagrange_update`), α_λ = K_i. The proportional
  term reacts to a violation at once and lets λ fall as soon as the cost is under budget; the
  integral term removes the remaining offset; the derivative term damps a rising cost. The
  bound λ_max keeps the penalty from outweighing the reward for good, the integral included
  (no wind-up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from smallctl.rl.algos.config import COST_ADV_NORMS
from smallctl.rl.algos.losses import masked_mean, masked_normalize


def episode_cost_estimate(
    cost: torch.Tensor, active: torch.Tensor, episode_length: float, cost_limit: float
) -> np.ndarray:
    """J_c^i estimated from one rollout: agent i's cost per env step of the rollout, times the
    steps an episode lasts (``episode_length``), as float64 [N].

    This is the cost an episode of that length would have at the rollout's rate: the quantity
    the budget d (per agent and episode) is compared with. Every iteration has one, so the
    multipliers move every iteration, even in envs whose episodes all end on the same
    iteration (a goal episode spans ten iterations of 100 steps). Counting per env step, not
    per active step, keeps the agents that finished early: their inactive steps cost nothing,
    as in their episodes. An agent that never acted in the rollout gets ``cost_limit``, an
    error of 0.

    Args:
        cost: [T, B, N] the training cost of each step (0 where inactive).
        active: bool [T, B, N].
        episode_length: Mean steps of an episode: of the episodes that ended in the rollout,
            or the env's ``max_steps`` where none did (every goal episode lasts that long).
        cost_limit: The budget d.
    """
    steps, envs = cost.shape[0], cost.shape[1]
    total = torch.where(active, cost, 0.0).sum(dim=(0, 1)).to(torch.float64)
    estimate = total / (steps * envs) * episode_length
    acted = active.any(dim=1).any(dim=0)
    return torch.where(acted, estimate, torch.tensor(cost_limit, dtype=torch.float64)).numpy()


def lagrange_update(lambdas: np.ndarray, mean_episode_cost: np.ndarray, cost_limit: float, lr: float) -> np.ndarray:
    """One projected gradient-ascent step per agent: lambda_i <- max(0, lambda_i + lr * (J_c^i - d)).

    Args:
        lambdas: [N] current multipliers.
        mean_episode_cost: [N] each agent's mean episode cost J_c^i over the episodes that
            finished in the last iteration (ground-truth or predicted, whichever the
            algorithm learns from).
        cost_limit: The budget d.
        lr: The step size alpha_lambda.

    Returns:
        [N] float64 new multipliers, never negative. Inputs are not modified.
    """
    step = lr * (np.asarray(mean_episode_cost, dtype=np.float64) - cost_limit)
    return np.maximum(0.0, np.asarray(lambdas, dtype=np.float64) + step)


@dataclass(frozen=True)
class PIDStep:
    """The result of one :func:`pid_lagrange_update`, each [N] float64.

    Attributes:
        lambdas: The new multipliers λ_i.
        integral: The new integral terms I_i (in multiplier units).
        last_cost: J_c^i of this update, the next update's previous cost.
    """

    lambdas: np.ndarray
    integral: np.ndarray
    last_cost: np.ndarray


def pid_lagrange_update(
    integral: np.ndarray,
    last_cost: np.ndarray,
    mean_episode_cost: np.ndarray,
    cost_limit: float,
    *,
    ki: float,
    kp: float = 0.0,
    kd: float = 0.0,
    lambda_max: float = math.inf,
) -> PIDStep:
    """One PID Lagrangian update per agent (see the module docstring).

    Args:
        integral: [N] the integral terms I_i (λ_init before the first update).
        last_cost: [N] the previous update's J_c^i; +inf before the first (no derivative term).
        mean_episode_cost: [N] J_c^i, the mean episode cost of each agent over the episodes
            that finished in the last iteration.
        cost_limit: The budget d per agent and episode.
        ki: The integral gain K_i (the paper's Lagrangian lr).
        kp: The proportional gain K_p.
        kd: The derivative gain K_d.
        lambda_max: The upper bound of λ_i and of I_i.

    Returns:
        The new multipliers and controller state. Inputs are not modified.
    """
    cost = np.asarray(mean_episode_cost, dtype=np.float64)
    error = cost - cost_limit
    new_integral = np.clip(np.asarray(integral, dtype=np.float64) + ki * error, 0.0, lambda_max)
    rise = np.maximum(0.0, cost - np.asarray(last_cost, dtype=np.float64))
    lambdas = np.clip(new_integral + kp * error + kd * rise, 0.0, lambda_max)
    return PIDStep(lambdas=lambdas, integral=new_integral, last_cost=cost.copy())


@dataclass(frozen=True)
class AdamStep:
    """The result of one :func:`adam_lagrange_update`, each [N] float64 but ``steps``.

    Attributes:
        lambdas: The new multipliers λ_i.
        first_moment: Adam's running mean of the gradient -(J_c^i - d).
        second_moment: Adam's running mean of its square.
        steps: How many updates the moments have seen (for Adam's bias correction).
    """

    lambdas: np.ndarray
    first_moment: np.ndarray
    second_moment: np.ndarray
    steps: int


def adam_lagrange_update(
    lambdas: np.ndarray,
    first_moment: np.ndarray,
    second_moment: np.ndarray,
    steps: int,
    mean_episode_cost: np.ndarray,
    cost_limit: float,
    *,
    lr: float,
    lambda_max: float = math.inf,
    betas: tuple[float, float] = (0.9, 0.999),
    eps: float = 1e-8,
) -> AdamStep:
    """One Adam step per agent on the loss -λ_i (J_c^i - d), then λ_i projected into [0, λ_max]
    (see the module docstring); the same as ``torch.optim.Adam`` on a λ parameter followed by
    a clamp.

    Args:
        lambdas: [N] current multipliers.
        first_moment, second_moment: [N] Adam's moments (zeros before the first update).
        steps: Updates the moments have seen so far.
        mean_episode_cost: [N] J_c^i, each agent's mean episode cost over the episodes that
            finished since the last update.
        cost_limit: The budget d per agent and episode.
        lr: Adam's learning rate: about the largest change of λ_i per update.
        lambda_max: The upper bound of λ_i.
        betas, eps: Adam's decay rates and denominator floor.

    Returns:
        The new multipliers and Adam state. Inputs are not modified.
    """
    gradient = -(np.asarray(mean_episode_cost, dtype=np.float64) - cost_limit)
    beta1, beta2 = betas
    m = beta1 * np.asarray(first_moment, dtype=np.float64) + (1 - beta1) * gradient
    v = beta2 * np.asarray(second_moment, dtype=np.float64) + (1 - beta2) * gradient**2
    t = steps + 1
    step = lr * (m / (1 - beta1**t)) / (np.sqrt(v / (1 - beta2**t)) + eps)
    new = np.clip(np.asarray(lambdas, dtype=np.float64) - step, 0.0, lambda_max)
    return AdamStep(lambdas=new, first_moment=m, second_moment=v, steps=t)


def actor_advantage(
    reward_adv: torch.Tensor,
    cost_adv: torch.Tensor | None,
    lambdas: torch.Tensor,
    active: torch.Tensor,
    *,
    normalize: bool,
    cost_adv_norm: str,
    penalty_scaling: bool,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Every agent's actor advantage A^i (see the module docstring).

    Args:
        reward_adv: [T, B] A_r, shared by the team.
        cost_adv: [T, B, N] A_c^i, or None for the unconstrained algorithms (A^i = N(A_r)).
        lambdas: [N] the multipliers.
        active: bool [T, B, N] the samples that enter the losses (statistics are taken over
            these only; the others get 0).
        normalize: Normalise at all (``adv_norm``); without, A^i = A_r - λ_i A_c^i.
        cost_adv_norm: One of :data:`COST_ADV_NORMS`.
        penalty_scaling: Divide by 1 + λ_i.

    Returns:
        ``(A, reward_term, penalty_term)``, each [T, B, N]: the advantage, and the two parts it
        was combined from, A_r and λ_i A_c^i, in the units they were combined in; the penalty
        term is None without cost advantages.
    """
    if cost_adv_norm not in COST_ADV_NORMS:
        raise ValueError(f"cost_adv_norm must be one of {COST_ADV_NORMS}, not {cost_adv_norm!r}")
    n_agents = active.shape[-1]
    reward = reward_adv.unsqueeze(-1).expand(-1, -1, n_agents)
    if cost_adv is None:
        return (masked_normalize(reward, active) if normalize else reward), reward, None
    separate = normalize and cost_adv_norm != "combined"
    if separate:
        reward = masked_normalize(reward, active)
        per_agent = [(cost_adv[..., i], active[..., i]) for i in range(n_agents)]
        if cost_adv_norm == "standard":
            cost_adv = torch.stack([masked_normalize(a_c, mask) for a_c, mask in per_agent], dim=-1)
        else:
            cost_adv = torch.stack(
                [torch.where(mask, a_c - masked_mean(a_c, mask), 0.0) for a_c, mask in per_agent], dim=-1
            )
    lam = lambdas.to(reward.dtype)
    penalty = lam * cost_adv
    advantage = reward - penalty
    if normalize and not separate:
        advantage = masked_normalize(advantage, active)
    if penalty_scaling:
        advantage = advantage / (1.0 + lam)
    return advantage, reward, penalty
