"""The Lagrange multiplier update: projection at 0 and the sign of the step."""

import numpy as np

from smallctl.algos.lagrange import lagrange_update


def test_step_follows_the_constraint_violation():
    lambdas = np.array([0.78, 0.78])
    new = lagrange_update(lambdas, mean_episode_cost=np.array([5.0, 0.0]), cost_limit=1.0, lr=0.1)
    np.testing.assert_allclose(new, [0.78 + 0.1 * 4.0, 0.78 - 0.1 * 1.0])
    np.testing.assert_array_equal(lambdas, [0.78, 0.78])  # a pure function


def test_projection_keeps_multipliers_non_negative():
    new = lagrange_update(np.array([0.05, 0.0]), mean_episode_cost=np.array([0.0, 0.0]), cost_limit=3.0, lr=1.0)
    np.testing.assert_array_equal(new, [0.0, 0.0])
    assert lagrange_update(np.array([0.0]), np.array([2.0]), 2.0, 1.0)[0] == 0.0
