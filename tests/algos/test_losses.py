"""Masked losses and statistics: inactive agents never count and never make NaN."""

import math

import torch

from smallctl.rl.algos.losses import clipped_huber_value_loss, masked_mean, masked_normalize, ppo_clip_loss


def test_masked_normalize_with_inactive_agents_has_no_nan():
    advantages = torch.tensor([[1.0, float("nan")], [3.0, float("inf")], [5.0, 7.0]])
    mask = torch.tensor([[True, False], [True, False], [True, True]])
    out = masked_normalize(advantages, mask)
    assert torch.isfinite(out).all()
    assert (out[~mask] == 0).all()
    active = out[mask]
    assert abs(active.mean().item()) < 1e-6
    assert math.isclose(active.pow(2).mean().sqrt().item(), 1.0, rel_tol=1e-5)
    expected = (torch.tensor([1.0, 3.0, 5.0, 7.0]) - 4.0) / torch.tensor([1.0, 3.0, 5.0, 7.0]).std(unbiased=False)
    torch.testing.assert_close(active, expected, rtol=1e-5, atol=1e-6)


def test_all_inactive_gives_zeros_not_nan():
    out = masked_normalize(torch.randn(4, 2), torch.zeros(4, 2, dtype=torch.bool))
    assert (out == 0).all()
    assert masked_mean(torch.randn(3), torch.zeros(3, dtype=torch.bool)).item() == 0.0


def test_ppo_loss_ignores_inactive_samples_and_their_gradients():
    log_prob = torch.tensor([-1.0, -2.0, -0.5], requires_grad=True)
    old = torch.tensor([-1.1, -2.0, -9.0])
    advantages = torch.tensor([1.0, -1.0, 100.0])
    mask = torch.tensor([True, True, False])
    loss, info = ppo_clip_loss(log_prob, old, advantages, mask, clip=0.2)
    ratio = torch.exp(torch.tensor([0.1, 0.0]))
    expected = -torch.min(ratio * advantages[:2], ratio.clamp(0.8, 1.2) * advantages[:2]).mean()
    torch.testing.assert_close(loss, expected)
    loss.backward()
    assert log_prob.grad[2] == 0.0
    assert info.clipfrac == 0.0 and info.approx_kl > 0.0


def test_clipped_huber_value_loss_takes_the_worse_of_clipped_and_unclipped():
    values, old, target = torch.tensor([2.0]), torch.tensor([0.0]), torch.tensor([1.0])
    loss = clipped_huber_value_loss(values, old, target, torch.tensor([True]), clip=0.2, delta=10.0)
    # unclipped error 1.0 -> 0.5; clipped prediction 0.2, error 0.8 -> 0.32: the max is 0.5.
    assert math.isclose(loss.item(), 0.5)
    large = clipped_huber_value_loss(
        torch.tensor([30.0]), torch.tensor([30.0]), torch.tensor([0.0]), torch.tensor([True]), clip=0.2, delta=10.0
    )
    assert math.isclose(large.item(), 10.0 * (30.0 - 5.0))  # linear beyond delta
