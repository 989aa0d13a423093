"""The value normaliser: statistics in buffers, per-critic and per-agent, masked."""

import pytest
import torch

from smallctl.rl.algos.normalizer import InputNormalizer, ValueNormalizer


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


def test_input_normalizer_keeps_the_exact_mean_and_variance_of_every_fold() -> None:
    torch.manual_seed(0)
    batches = [torch.randn(50, 3) * torch.tensor([1.0, 10.0, 0.1]) + torch.tensor([9.81, -2.0, 0.0]) for _ in range(4)]
    norm = InputNormalizer(3)
    assert torch.equal(norm(batches[0]), batches[0])  # the identity before the first fold
    for batch in batches:
        norm.update(batch)
    everything = torch.cat(batches).double()
    torch.testing.assert_close(norm.mean, everything.mean(0))
    torch.testing.assert_close(norm.var, everything.var(0, unbiased=False))
    out = norm(everything.float())
    torch.testing.assert_close(out.mean(0), torch.zeros(3), atol=1e-5, rtol=0)
    torch.testing.assert_close(out.std(0, unbiased=False), torch.ones(3), atol=1e-4, rtol=0)


def test_input_normalizer_masks_floors_and_clips_and_round_trips_through_state_dict() -> None:
    norm = InputNormalizer(2, clip=5.0, min_var=1e-4)
    x = torch.tensor([[1.0, 9.81], [3.0, 9.81], [1000.0, -1000.0]])
    norm.update(x, mask=torch.tensor([True, True, False]))  # the third row is not counted
    torch.testing.assert_close(norm.mean, torch.tensor([2.0, 9.81], dtype=torch.float64))
    out = norm(torch.tensor([[2.0, 9.82], [100.0, 9.81]]))
    assert out[0, 1].item() == pytest.approx(1.0, rel=1e-3)  # a constant feature is scaled by the floor's std 0.01
    assert out[1, 0].item() == 5.0  # clipped
    copy = InputNormalizer(2, clip=5.0)
    copy.load_state_dict(norm.state_dict())
    torch.testing.assert_close(copy(x), norm(x))
