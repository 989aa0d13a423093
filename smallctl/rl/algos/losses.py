"""The PPO-family losses, each masking inactive (finished) agents out explicitly.

Masks are bool tensors shaped like the per-sample quantities: True where the sample counts.
Masked entries are excluded with ``torch.where``, never by multiplying NaN-filled values,
so an agent that finished early cannot turn a loss or a statistic into NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``x`` over the entries where ``mask`` holds (0 when none does)."""
    mask = mask.expand_as(x)
    return torch.where(mask, x, 0.0).sum() / mask.sum().clamp(min=1)


def masked_normalize(x: torch.Tensor, mask: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """``x`` shifted and scaled to mean 0 and std 1 over the masked entries; 0 elsewhere."""
    mask = mask.expand_as(x)
    mean = masked_mean(x, mask)
    var = masked_mean((x - mean) ** 2, mask)
    return torch.where(mask, (x - mean) / (var.sqrt() + eps), 0.0)


@dataclass(frozen=True)
class PolicyLossInfo:
    """Diagnostics of one policy loss evaluation, as detached 0-dim tensors (the updates
    average them over their minibatches and read them out once, at the end).

    Attributes:
        approx_kl: The k3 estimate of KL(old || new): mean of (r - 1) - log r.
        clipfrac: Fraction of samples whose ratio left [1 - clip, 1 + clip].
    """

    approx_kl: torch.Tensor
    clipfrac: torch.Tensor


def ppo_clip_loss(
    log_prob: torch.Tensor,
    old_log_prob: torch.Tensor,
    advantages: torch.Tensor,
    mask: torch.Tensor,
    clip: float,
    factor: torch.Tensor | None = None,
) -> tuple[torch.Tensor, PolicyLossInfo]:
    """The clipped surrogate, negated for minimisation: -E[M * min(r A, clip(r) A)].

    Args:
        log_prob: Log-probabilities of the taken actions under the current policy.
        old_log_prob: The same under the policy that collected the data.
        advantages: The actor's advantage (A_r, or A_r - lambda A_c for the Lagrangian forms).
        mask: Samples that count (active agents).
        clip: The ratio clip epsilon.
        factor: HAPPO's compounding factor M (detached), or None for M = 1.
    """
    log_ratio = log_prob - old_log_prob
    ratio = log_ratio.exp()
    surrogate = torch.min(ratio * advantages, ratio.clamp(1.0 - clip, 1.0 + clip) * advantages)
    if factor is not None:
        surrogate = factor * surrogate
    loss = -masked_mean(surrogate, mask)
    with torch.no_grad():
        approx_kl = masked_mean((ratio - 1.0) - log_ratio, mask)
        clipfrac = masked_mean(((ratio - 1.0).abs() > clip).to(ratio.dtype), mask)
    return loss, PolicyLossInfo(approx_kl=approx_kl, clipfrac=clipfrac)


def clipped_huber_value_loss(
    values: torch.Tensor,
    old_values: torch.Tensor,
    targets: torch.Tensor,
    mask: torch.Tensor | None,
    clip: float,
    delta: float,
) -> torch.Tensor:
    """max(Huber(v - target), Huber(v_clipped - target)), averaged over the mask (over every
    sample when ``mask`` is None).

    ``v_clipped = old + clamp(v - old, -clip, clip)`` keeps the critic from moving far from
    the prediction it made while collecting the data. All arguments are in the critic's
    normalised units.
    """
    clipped = old_values + (values - old_values).clamp(-clip, clip)
    loss = torch.max(
        F.huber_loss(values, targets, reduction="none", delta=delta),
        F.huber_loss(clipped, targets, reduction="none", delta=delta),
    )
    return loss.mean() if mask is None else masked_mean(loss, mask)


def entropy_bonus(entropy: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean policy entropy over the mask (the loss subtracts ``entropy_coef`` times it)."""
    return masked_mean(entropy, mask)
