"""The one-hot encoding of code entries against a plain loop, and nets that read it."""

import numpy as np
import torch

from smallctl.envs.grid import world
from smallctl.envs.grid.env import GridEnv
from smallctl.envs.layout import CodeGroup, InputLayout
from smallctl.rl.algos.encoding import OneHotEncoder
from smallctl.rl.algos.networks import ConditionedMLP

LAYOUT = InputLayout(6, (CodeGroup("object", (0, 3), (1, 2, 9)), CodeGroup("state", (4,), (0, 1))))


def _loop_encoding(x: np.ndarray, layout: InputLayout) -> np.ndarray:
    """Numeric entries, then each group's entries one-hot, in plain Python."""
    rows = []
    for row in x:
        out = [row[i] for i in layout.numeric]
        for group in layout.groups:
            for i in group.entries:
                out += [float(row[i] == v) for v in group.values]
        rows.append(out)
    return np.array(rows, dtype=np.float32)


def test_one_hot_encoding_matches_a_plain_loop():
    x = torch.tensor(
        [[9.0, 0.5, -1.0, 2.0, 1.0, 7.0], [1.0, 0.0, 3.0, 4.0, 0.0, 0.0]]
    )  # 4 is no object code: all zeros
    encoder = OneHotEncoder(LAYOUT)
    assert LAYOUT.numeric == (1, 2, 5) and encoder.encoded_size == 3 + 2 * 3 + 2
    got = torch.cat([encoder.numeric(x), encoder.one_hot(x)], dim=-1)
    np.testing.assert_array_equal(got.numpy(), _loop_encoding(x.numpy(), LAYOUT))


def test_a_net_with_a_layout_reads_normalised_numbers_then_one_hot_codes():
    torch.manual_seed(0)
    net = ConditionedMLP(1, 6, torch.randn(2, 3), hidden=8, out_dim=2, out_gain=1.0, obs_norm="running", layout=LAYOUT)
    assert net.members[0].l1.weight.shape == (8, LAYOUT.encoded_size) and net.input_norm.mean.shape == (3,)
    x = torch.tensor([[9.0, 0.5, -1.0, 2.0, 1.0, 7.0], [1.0, 1.5, 3.0, 9.0, 0.0, 1.0]])
    net.fold(x)
    prepared = net.prepare(x)
    np.testing.assert_allclose(
        prepared[:, :3].numpy(), [[-1.0, -1.0, 1.0], [1.0, 1.0, -1.0]], atol=1e-6
    )  # only the numbers are normalised
    np.testing.assert_array_equal(prepared[:, 3:].numpy(), _loop_encoding(x.numpy(), LAYOUT)[:, 3:])


def test_grid_observations_encode_every_view_code_they_hold():
    env = GridEnv(layout="random")
    obs, _ = env.reset(seed=3)
    encoder = OneHotEncoder(env.obs_layout)
    codes = encoder.one_hot(torch.from_numpy(np.stack(list(obs.values()))))
    # Every view cell lights exactly one object, one colour and one state feature.
    per_cell = codes.reshape(2, -1)
    assert per_cell.sum(1).tolist() == [3 * world.VIEW_CELLS] * 2
    assert encoder.numeric_size == 4 + world.N_COLOURS
