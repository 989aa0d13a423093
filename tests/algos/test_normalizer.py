"""The value normaliser: statistics in buffers, per-critic and per-agent, masked."""

import torch

from smallctl.algos.normalizer import ValueNormalizer


def test_statistics_are_buffers_in_the_state_dict():
    norm = ValueNormalizer((2,))
    norm.update(torch.randn(50, 2) * 3 + 5)
    state = norm.state_dict()
    assert set(state) == {"running_mean", "running_mean_sq", "debiasing_term"}
    copy = ValueNormalizer((2,))
    copy.load_state_dict(state)
    x = torch.randn(4, 2)
    torch.testing.assert_close(copy.normalize(x), norm.normalize(x))


def test_normalize_and_denormalize_are_inverse_and_standardise():
    torch.manual_seed(0)
    norm = ValueNormalizer(())
    data = torch.randn(10_000) * 4.0 + 7.0
    norm.update(data)
    normalised = norm.normalize(data)
    assert abs(normalised.mean().item()) < 0.05 and abs(normalised.std().item() - 1.0) < 0.05
    torch.testing.assert_close(norm.denormalize(normalised), data, rtol=1e-4, atol=1e-4)


def test_masked_entries_and_unseen_agents_leave_statistics_alone():
    norm = ValueNormalizer((2,))
    targets = torch.tensor([[1.0, 1e6], [3.0, -1e6]])
    mask = torch.tensor([[True, False], [True, False]])
    norm.update(targets, mask)
    assert norm.running_mean[1] == 0.0 and norm.debiasing_term[1] == 0.0
    torch.testing.assert_close(norm.denormalize(torch.zeros(2))[0], torch.tensor(2.0))


def test_disabled_normaliser_is_the_identity():
    norm = ValueNormalizer((), enabled=False)
    x = torch.randn(5)
    norm.update(x * 100)
    assert torch.equal(norm.normalize(x), x) and torch.equal(norm.denormalize(x), x)
