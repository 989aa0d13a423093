"""GAE against a plain Python loop, with terminations and truncations."""

import numpy as np
import torch

from smallctl.rl.algos.gae import gae


def reference_gae(rewards, values, final_values, last_value, terminated, truncated, gamma, lam):
    """Per env, walk backwards: bootstrap from the next state's value inside an episode, from
    V(s_T) of the final state on truncation, from nothing on termination."""
    steps, envs = rewards.shape
    advantages = np.zeros_like(rewards)
    for b in range(envs):
        running = 0.0
        for t in reversed(range(steps)):
            if terminated[t, b]:
                next_value, carry = 0.0, 0.0
            elif truncated[t, b]:
                next_value, carry = final_values[t, b], 0.0
            else:
                next_value = values[t + 1, b] if t + 1 < steps else last_value[b]
                carry = running
            delta = rewards[t, b] + gamma * next_value - values[t, b]
            running = delta + gamma * lam * carry
            advantages[t, b] = running
    return advantages


def test_gae_matches_python_loop_with_terminations_and_truncations():
    rng = np.random.default_rng(0)
    steps, envs, gamma, lam = 37, 6, 0.95, 0.9
    rewards = rng.normal(size=(steps, envs))
    values = rng.normal(size=(steps, envs))
    final_values = rng.normal(size=(steps, envs))
    last_value = rng.normal(size=envs)
    ends = rng.random((steps, envs)) < 0.15
    truncated = ends & (rng.random((steps, envs)) < 0.5)
    terminated = ends & ~truncated
    assert terminated.sum() > 3 and truncated.sum() > 3

    next_values = np.concatenate([values[1:], last_value[None]])
    next_values = np.where(truncated, final_values, next_values)
    t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    advantages, returns = gae(
        t(rewards), t(values), t(next_values), torch.as_tensor(terminated), torch.as_tensor(ends), gamma, lam
    )

    expected = reference_gae(rewards, values, final_values, last_value, terminated, truncated, gamma, lam)
    np.testing.assert_allclose(advantages.numpy(), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(returns.numpy(), expected + values, rtol=1e-12, atol=1e-12)


def test_truncation_bootstraps_and_termination_does_not():
    one = torch.ones(1, 1)
    kwargs = dict(rewards=one, values=torch.zeros(1, 1), next_values=torch.full((1, 1), 10.0), gamma=0.5, lam=1.0)
    truncated, _ = gae(
        terminated=torch.zeros(1, 1, dtype=torch.bool), ended=torch.ones(1, 1, dtype=torch.bool), **kwargs
    )
    terminated, _ = gae(
        terminated=torch.ones(1, 1, dtype=torch.bool), ended=torch.ones(1, 1, dtype=torch.bool), **kwargs
    )
    assert truncated.item() == 1.0 + 0.5 * 10.0
    assert terminated.item() == 1.0
