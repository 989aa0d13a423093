"""A running normaliser of critic targets, one per critic (its statistics are buffers)."""

from __future__ import annotations

import torch
from torch import nn


class ValueNormalizer(nn.Module):
    """Debiased exponential running mean and variance of value targets (as in MAPPO's ValueNorm).

    The critic predicts normalised values; targets are normalised with the current statistics
    and predictions denormalised before GAE. The statistics are ``register_buffer``\\ s, so a
    critic's ``state_dict()`` carries them. Each critic owns its own normaliser (the
    reference code's one normaliser shared by reward and cost critics is a known trap), and
    :meth:`update` is called once per iteration.

    Args:
        shape: Shape of one target, e.g. ``()`` for the reward critic, ``(n_agents,)`` for the
            per-agent cost critics: each agent's statistics are kept apart.
        beta: Decay of the running statistics.
        enabled: When False the normaliser is the identity (``--no-value-norm``).
        eps: Floor of the variance and of the debiasing term.
    """

    def __init__(self, shape: tuple[int, ...] = (), *, beta: float = 0.99999, enabled: bool = True, eps: float = 1e-5) -> None:
        super().__init__()
        self.beta = beta
        self.enabled = enabled
        self.eps = eps
        self.register_buffer("running_mean", torch.zeros(shape, dtype=torch.float64))
        self.register_buffer("running_mean_sq", torch.zeros(shape, dtype=torch.float64))
        self.register_buffer("debiasing_term", torch.zeros(shape, dtype=torch.float64))

    def _mean_var(self) -> tuple[torch.Tensor, torch.Tensor]:
        debias = self.debiasing_term.clamp(min=self.eps)
        mean = self.running_mean / debias
        var = (self.running_mean_sq / debias - mean**2).clamp(min=1e-2)
        return mean, var

    @torch.no_grad()
    def update(self, targets: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Fold a batch of targets [..., *shape] into the statistics; ``mask`` selects valid ones.

        An entry of the target shape with no valid sample in the batch keeps its statistics.
        """
        if not self.enabled:
            return
        x = targets.to(torch.float64)
        weight = torch.ones_like(x) if mask is None else mask.to(torch.float64).expand_as(x)
        lead = tuple(range(x.dim() - self.running_mean.dim()))
        count = weight.sum(dim=lead)
        seen = count > 0
        safe = count.clamp(min=1.0)
        batch_mean = (weight * x).sum(dim=lead) / safe
        batch_mean_sq = (weight * x**2).sum(dim=lead) / safe
        beta = torch.where(seen, torch.tensor(self.beta, dtype=torch.float64), torch.tensor(1.0, dtype=torch.float64))
        self.running_mean.mul_(beta).add_(batch_mean * (1.0 - beta))
        self.running_mean_sq.mul_(beta).add_(batch_mean_sq * (1.0 - beta))
        self.debiasing_term.mul_(beta).add_(1.0 - beta)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` in the critic's normalised units."""
        if not self.enabled:
            return x
        mean, var = self._mean_var()
        return ((x - mean) / var.sqrt()).to(x.dtype)

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        """A normalised prediction ``x`` back in reward (or cost) units."""
        if not self.enabled:
            return x
        mean, var = self._mean_var()
        return (x * var.sqrt() + mean).to(x.dtype)
