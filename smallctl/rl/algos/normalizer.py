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

    def __init__(
        self, shape: tuple[int, ...] = (), *, beta: float = 0.99999, enabled: bool = True, eps: float = 1e-5
    ) -> None:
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


class InputNormalizer(nn.Module):
    """Running mean and variance of network inputs (observations or states), per feature.

    Inputs become ``clip((x - mean) / sqrt(var), -clip, clip)``, as the observation
    normalisers of most PPO implementations do, so every feature enters the first layer on a
    comparable scale and none dominates because its raw reading is large (Goal's constant
    accelerometer-z of 9.81) or tiny (a lidar bin that is rarely lit). The statistics are the
    exact mean and variance of every input folded in so far (Chan et al.'s parallel update),
    kept as float64 buffers, so ``state_dict()`` and checkpoints carry them.

    The learner folds each iteration's inputs in once, *after* that iteration's update: the
    statistics stay fixed while a rollout is collected and while it is trained on, so the
    log-probabilities recorded during the rollout are those the update's ratios start from.
    Before the first fold it is the identity.

    Args:
        size: Features per input.
        clip: Bound of the normalised values.
        min_var: Floor of the variance: a feature that barely varies is not blown up into
            noise of unit size.
    """

    def __init__(self, size: int, *, clip: float = 10.0, min_var: float = 1e-4) -> None:
        super().__init__()
        self.clip = clip
        self.min_var = min_var
        self.register_buffer("mean", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("var", torch.ones(size, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self._scale: tuple[torch.Tensor, torch.Tensor] | None = None

    @torch.no_grad()
    def update(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Fold inputs ``x`` [..., size] in; ``mask`` [...] selects the ones to count."""
        x = x.reshape(-1, x.shape[-1]).to(torch.float64)
        if mask is not None:
            x = x[mask.reshape(-1)]
        n = x.shape[0]
        if n == 0:
            return
        batch_mean, batch_var = x.mean(0), x.var(0, unbiased=False)
        total = self.count + n
        delta = batch_mean - self.mean
        self.var.copy_((self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total)
        self.mean.add_(delta * n / total)
        self.count.copy_(total)
        self._scale = None

    def _shift_scale(self) -> tuple[torch.Tensor, torch.Tensor]:
        """float32 mean and 1 / std, computed once per change of the statistics."""
        if self._scale is None:
            self._scale = (self.mean.float(), self.var.clamp(min=self.min_var).rsqrt().float())
        return self._scale

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` normalised and clipped (unchanged before the first :meth:`update`)."""
        if self.count.item() == 0:
            return x
        mean, inv_std = self._shift_scale()
        return ((x - mean) * inv_std).clamp_(-self.clip, self.clip)

    def _load_from_state_dict(self, *args, **kwargs) -> None:  # noqa: ANN002, ANN003 (nn.Module's hook signature)
        super()._load_from_state_dict(*args, **kwargs)
        self._scale = None
