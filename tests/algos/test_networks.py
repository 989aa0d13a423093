"""Actors and critics: E_l conditioning equals concatenation; members are independent;
distributions match torch's; orthogonal init."""

import gymnasium as gym
import numpy as np
import torch
from torch.distributions import Categorical, Normal

from smallctl.rl.algos.networks import Actor, ConditionedMLP, Critic


def _concat_reference(member, x, e, obs_norm):
    """The member's MLP applied to torch.cat([x, E_l]) with ordinary Linear calls."""
    if obs_norm == "layer":
        x = torch.nn.functional.layer_norm(x, (x.shape[-1],))
    w1 = torch.cat([member.l1.weight, member.l1_e], dim=1)
    h = torch.relu(torch.nn.functional.linear(torch.cat([x, e], dim=-1), w1, member.l1.bias))
    return member.l3(torch.relu(member.l2(h)))


def test_first_layer_split_equals_concatenating_the_embedding():
    torch.manual_seed(0)
    embeddings = torch.randn(5, 8)
    net = ConditionedMLP(3, 6, embeddings, hidden=16, out_dim=4, out_gain=1.0, obs_norm="layer")
    x = torch.randn(3, 10, 6)
    rows = torch.randint(0, 5, (3, 10))
    out = net(x, rows)
    for m in range(3):
        expected = _concat_reference(net.members[m], x[m], embeddings[rows[m]], obs_norm="layer")
        torch.testing.assert_close(out[m], expected, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(net(x[m], rows[m], member=m), expected, rtol=1e-5, atol=1e-6)


def test_members_have_separate_parameters():
    net = ConditionedMLP(2, 3, torch.randn(2, 4), hidden=8, out_dim=1, out_gain=1.0, obs_norm="none")
    first, second = (set(map(id, m.parameters())) for m in net.members)
    assert first.isdisjoint(second)
    loss = net(torch.randn(5, 3), torch.zeros(5, dtype=torch.long), member=0).sum()
    loss.backward()
    assert all(p.grad is None for p in net.members[1].parameters())


def test_orthogonal_init():
    net = ConditionedMLP(1, 10, torch.zeros(1, 6), hidden=16, out_dim=3, out_gain=0.01, obs_norm="none")
    w = torch.cat([net.members[0].l1.weight, net.members[0].l1_e], dim=1).detach()
    torch.testing.assert_close(w @ w.T, 2.0 * torch.eye(16), rtol=1e-4, atol=1e-4)
    assert net.members[0].l3.weight.abs().max() < 0.05
    assert all((m.bias == 0).all() for m in (net.members[0].l1, net.members[0].l2, net.members[0].l3))


def test_categorical_actor_matches_torch_categorical():
    torch.manual_seed(0)
    actor = Actor(
        members=2,
        n_agents=2,
        obs_dim=5,
        action_space=gym.spaces.Discrete(4),
        embeddings=torch.randn(3, 2),
        hidden=8,
        obs_norm="layer",
        log_std_init=0.0,
    )
    obs, rows = torch.randn(7, 2, 5), torch.randint(0, 3, (7,))
    dist = actor.dist_agents(obs, rows)
    actions, log_prob, _ = actor.act(obs, rows)
    reference = Categorical(logits=dist.log_probs)
    torch.testing.assert_close(log_prob, reference.log_prob(actions))
    torch.testing.assert_close(dist.entropy(), reference.entropy())
    assert actions.shape == (7, 2) and ((actions >= 0) & (actions < 4)).all()
    greedy, _, _ = actor.act(obs, rows, deterministic=True)
    assert torch.equal(greedy, dist.log_probs.argmax(-1))


def test_categorical_sampling_follows_the_probabilities():
    torch.manual_seed(0)
    from smallctl.rl.algos.networks import CategoricalDist

    probs = torch.tensor([0.1, 0.2, 0.7])
    samples = CategoricalDist(probs.log().expand(20_000, 3)).sample()
    freq = torch.bincount(samples, minlength=3).float() / 20_000
    torch.testing.assert_close(freq, probs, atol=0.015, rtol=0)


def test_gaussian_actor_for_box_actions():
    torch.manual_seed(0)
    space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
    for members in (1, 2):
        actor = Actor(
            members=members,
            n_agents=2,
            obs_dim=5,
            action_space=space,
            embeddings=torch.randn(3, 2),
            hidden=8,
            obs_norm="layer",
            log_std_init=-0.5,
        )
        obs, rows = torch.randn(6, 2, 5), torch.randint(0, 3, (6,))
        actions, log_prob, _ = actor.act(obs, rows)
        dist = actor.dist_agents(obs, rows)
        reference = Normal(dist.mean, torch.full_like(dist.mean, np.exp(-0.5)))
        torch.testing.assert_close(log_prob, reference.log_prob(actions).sum(-1))
        torch.testing.assert_close(dist.entropy(), reference.entropy().sum(-1))
        assert actions.shape == (6, 2, 3)
        clipped = actor.to_env(actions * 10)
        assert clipped.abs().max() <= 1.0
        assert len(actor.member_parameters(0)) == 8  # 3 layers x (weight, bias), W_E, log_std


def test_critic_outputs_one_value_per_member():
    critic = Critic(members=3, state_dim=4, embeddings=torch.randn(2, 5), hidden=8, obs_norm="layer")
    assert critic(torch.randn(9, 4), torch.zeros(9, dtype=torch.long)).shape == (9, 3)
