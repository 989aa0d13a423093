"""The Lagrangian parts: the multiplier updates against plain loops, and the actor advantage."""

import math

import numpy as np
import pytest
import torch

from smallctl.rl.algos.lagrange import (
    actor_advantage,
    adam_lagrange_update,
    episode_cost_estimate,
    lagrange_update,
    pid_lagrange_update,
)
from smallctl.rl.algos.losses import masked_normalize


def test_step_follows_the_constraint_violation():
    lambdas = np.array([0.78, 0.78])
    new = lagrange_update(lambdas, mean_episode_cost=np.array([5.0, 0.0]), cost_limit=1.0, lr=0.1)
    np.testing.assert_allclose(new, [0.78 + 0.1 * 4.0, 0.78 - 0.1 * 1.0])
    np.testing.assert_array_equal(lambdas, [0.78, 0.78])  # a pure function


def test_projection_keeps_multipliers_non_negative():
    new = lagrange_update(np.array([0.05, 0.0]), mean_episode_cost=np.array([0.0, 0.0]), cost_limit=3.0, lr=1.0)
    np.testing.assert_array_equal(new, [0.0, 0.0])
    assert lagrange_update(np.array([0.0]), np.array([2.0]), 2.0, 1.0)[0] == 0.0


def reference_pid(costs, cost_limit, lambda_init, ki, kp, kd, lambda_max):
    """Stooke, Achiam & Abbeel (2020), Algorithm 2, one agent at a time in plain Python, with the
    integral kept in multiplier units (I = K_i * their I), started at lambda_init and, like λ,
    kept in [0, lambda_max]."""
    steps, agents = costs.shape
    out = np.zeros_like(costs)
    for i in range(agents):
        integral, previous = lambda_init, None
        for k in range(steps):
            error = costs[k, i] - cost_limit
            integral = min(lambda_max, max(0.0, integral + ki * error))
            derivative = 0.0 if previous is None else max(0.0, costs[k, i] - previous)
            out[k, i] = min(lambda_max, max(0.0, integral + kp * error + kd * derivative))
            previous = costs[k, i]
    return out


@pytest.mark.parametrize(
    "kp,kd,lambda_max", [(0.0, 0.0, 100.0), (0.05, 0.0, 100.0), (0.05, 0.2, 100.0), (0.05, 0.2, 0.6)]
)
def test_pid_lagrangian_matches_a_plain_loop(kp, kd, lambda_max):
    rng = np.random.default_rng(0)
    costs = rng.gamma(2.0, 3.0, size=(40, 3))
    costs[15:25] = 0.0  # a safe stretch: the integral and lambda must come down and be projected at 0
    integral, last = np.full(3, 0.5), np.full(3, np.inf)
    got = []
    for k in range(len(costs)):
        step = pid_lagrange_update(integral, last, costs[k], 4.0, ki=0.02, kp=kp, kd=kd, lambda_max=lambda_max)
        integral, last = step.integral, step.last_cost
        got.append(step.lambdas)
    got = np.array(got)
    np.testing.assert_allclose(got, reference_pid(costs, 4.0, 0.5, 0.02, kp, kd, lambda_max), rtol=1e-12, atol=1e-12)
    assert (got >= 0).all() and (got == 0).any() and (got <= lambda_max).all()
    if lambda_max < 1:
        assert (got == lambda_max).any()


def test_pid_without_p_and_d_is_the_papers_gradient_ascent():
    rng = np.random.default_rng(1)
    lambdas = integral = np.full(2, 0.78)
    last = np.full(2, np.inf)
    for _ in range(20):
        cost = rng.gamma(1.0, 2.0, size=2)
        lambdas = lagrange_update(lambdas, cost, 1.5, 0.01)
        step = pid_lagrange_update(integral, last, cost, 1.5, ki=0.01)
        integral, last = step.integral, step.last_cost
        np.testing.assert_array_equal(step.lambdas, lambdas)


def _advantages(seed=0, steps=7, envs=5, agents=2):
    rng = np.random.default_rng(seed)
    reward = torch.as_tensor(rng.normal(size=(steps, envs)) * 0.2)
    cost = torch.as_tensor(rng.normal(size=(steps, envs, agents)) * 3.0 + 1.0)
    active = torch.as_tensor(rng.random((steps, envs, agents)) < 0.8)
    return reward, cost, active


def test_combined_advantage_normalises_the_combination():
    reward, cost, active = _advantages()
    lambdas = torch.tensor([0.78, 0.2], dtype=torch.float64)
    a, reward_term, penalty = actor_advantage(
        reward, cost, lambdas, active, normalize=True, cost_adv_norm="combined", penalty_scaling=False
    )
    expected = masked_normalize(reward.unsqueeze(-1) - lambdas * cost, active)
    torch.testing.assert_close(a, expected)
    torch.testing.assert_close(penalty, lambdas * cost)
    torch.testing.assert_close(reward_term, reward.unsqueeze(-1).expand(-1, -1, 2))


def test_standard_advantage_normalises_reward_and_each_agents_cost_apart():
    reward, cost, active = _advantages()
    lambdas = torch.tensor([0.5, 2.0], dtype=torch.float64)
    a, _, _ = actor_advantage(
        reward, cost, lambdas, active, normalize=True, cost_adv_norm="standard", penalty_scaling=True
    )
    team = reward.unsqueeze(-1).expand(-1, -1, 2)[active]  # A_r's statistics: every active agent's sample
    mean, std = team.mean(), team.std(unbiased=False)
    for i in range(2):  # A_c^i's: agent i's own samples
        mask = active[..., i]
        r, c = reward[mask], cost[..., i][mask]
        r_hat = (r - mean) / (std + 1e-8)
        c_hat = (c - c.mean()) / (c.std(unbiased=False) + 1e-8)
        torch.testing.assert_close(a[..., i][mask], (r_hat - lambdas[i] * c_hat) / (1 + lambdas[i]))
        assert (a[..., i][~mask] == 0).all()


def test_centred_advantage_keeps_the_cost_units():
    reward, cost, active = _advantages()
    lambdas = torch.tensor([0.5, 2.0], dtype=torch.float64)
    a, _, penalty = actor_advantage(
        reward, cost, lambdas, active, normalize=True, cost_adv_norm="center", penalty_scaling=False
    )
    r_hat = masked_normalize(reward.unsqueeze(-1).expand(-1, -1, 2), active)
    for i in range(2):
        mask = active[..., i]
        c = cost[..., i][mask]
        torch.testing.assert_close(penalty[..., i][mask], lambdas[i] * (c - c.mean()))
        torch.testing.assert_close(a[..., i][mask], r_hat[..., i][mask] - lambdas[i] * (c - c.mean()))
        assert (a[..., i][~mask] == 0).all()
    with pytest.raises(ValueError, match="cost_adv_norm must be one of"):
        actor_advantage(reward, cost, lambdas, active, normalize=True, cost_adv_norm="centre", penalty_scaling=False)


def test_without_costs_the_advantage_is_the_normalised_reward_advantage():
    reward, _, active = _advantages()
    a, _, penalty = actor_advantage(
        reward,
        None,
        torch.zeros(2, dtype=torch.float64),
        active,
        normalize=True,
        cost_adv_norm="center",
        penalty_scaling=True,
    )
    torch.testing.assert_close(a, masked_normalize(reward.unsqueeze(-1).expand(-1, -1, 2), active))
    assert penalty is None


def test_an_agent_that_never_acted_gives_zeros_not_nan():
    reward, cost, active = _advantages()
    active[..., 1] = False
    a, _, _ = actor_advantage(
        reward,
        cost,
        torch.tensor([1.0, 1.0], dtype=torch.float64),
        active,
        normalize=True,
        cost_adv_norm="center",
        penalty_scaling=True,
    )
    assert torch.isfinite(a).all() and (a[..., 1] == 0).all()
    assert not math.isclose(a[..., 0].abs().sum().item(), 0.0)


def test_adam_multiplier_update_matches_torch_adam_with_a_clamp():
    rng = np.random.default_rng(1)
    costs = rng.gamma(2.0, 30.0, size=(60, 2))
    costs[10:50] = 0.0  # under budget: λ falls and is projected at 0
    lam = torch.zeros(2, dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.Adam([lam], lr=0.05)
    lambdas, m, v, steps = np.zeros(2), np.zeros(2), np.zeros(2), 0
    got, expected = [], []
    for cost in costs:
        optimizer.zero_grad()
        (-(lam * torch.from_numpy(cost - 25.0)).sum()).backward()
        optimizer.step()
        with torch.no_grad():
            lam.clamp_(0.0, 2.0)
        expected.append(lam.detach().numpy().copy())
        step = adam_lagrange_update(lambdas, m, v, steps, cost, 25.0, lr=0.05, lambda_max=2.0)
        lambdas, m, v, steps = step.lambdas, step.first_moment, step.second_moment, step.steps
        got.append(lambdas)
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)
    got = np.array(got)
    assert (got == 0).any() and (got > 0).any() and (got <= 2.0).all()


def test_adam_multiplier_step_does_not_depend_on_the_cost_scale():
    def trace(scale):
        lambdas, m, v, steps, out = np.zeros(1), np.zeros(1), np.zeros(1), 0, []
        for cost in (40.0, 35.0, 30.0, 20.0, 10.0, 5.0):
            step = adam_lagrange_update(lambdas, m, v, steps, np.array([cost * scale]), 10.0 * scale, lr=0.035)
            lambdas, m, v, steps = step.lambdas, step.first_moment, step.second_moment, step.steps
            out.append(lambdas[0])
        return np.array(out)

    np.testing.assert_allclose(trace(1.0), trace(0.7), rtol=1e-6)  # ĉ's scale against the ground truth's
    np.testing.assert_allclose(trace(1.0), trace(300.0), rtol=1e-6)
    assert trace(1.0)[0] == pytest.approx(0.035)  # the first step moves λ by lr


def test_the_episode_cost_estimate_is_the_cost_per_env_step_times_the_episode_length():
    rng = np.random.default_rng(2)
    active = rng.random((10, 4, 3)) < 0.7
    active[:, :, 2] = False  # agent 2 never acts: its estimate is the budget
    cost = np.where(active, rng.random((10, 4, 3)) < 0.2, 0.0).astype(np.float32)
    got = episode_cost_estimate(torch.from_numpy(cost), torch.from_numpy(active), episode_length=25.0, cost_limit=3.0)
    for i in range(2):
        assert got[i] == pytest.approx(cost[..., i].sum() / 40 * 25.0)  # 40 env steps, episodes of 25 steps
    assert got[2] == 3.0


def test_short_episodes_are_not_extrapolated_to_the_time_limit():
    # Episodes of 10 steps with one violation each, in a rollout of 100 steps: 1 per episode,
    # whatever the env's time limit.
    cost = torch.zeros(100, 2, 1)
    cost[::10] = 1.0
    active = torch.ones(100, 2, 1, dtype=torch.bool)
    assert episode_cost_estimate(cost, active, episode_length=10.0, cost_limit=0.0)[0] == pytest.approx(1.0)
