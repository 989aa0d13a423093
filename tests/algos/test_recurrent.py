"""The recurrent actor: a sequence equals step-by-step acting with resets, chunks cut a
rollout as the update reads it, and the chunked updates train."""

import gymnasium as gym
import pytest
import torch

from smallctl.core.errors import ConfigError
from smallctl.rl.algos.buffer import Sequences, chunked
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.algos.happo import HAPPO
from smallctl.rl.algos.mappo import MAPPO
from smallctl.rl.algos.networks import Actor, ConditionedMLP


@pytest.mark.parametrize("members", [1, 2])
def test_a_sequence_equals_acting_step_by_step_with_resets(members):
    torch.manual_seed(0)
    net = ConditionedMLP(
        members, 6, torch.randn(4, 3), hidden=8, out_dim=3, out_gain=1.0, obs_norm="layer", recurrent=True
    )
    length, n = 6, 5
    x, rows = torch.randn(length, n, 6), torch.randint(0, 4, (length, n))
    resets = torch.rand(length, n) < 0.3
    start = torch.randn(n, 8)
    for member in range(members):
        h, outs = start.clone(), []
        for t in range(length):
            h = torch.where(resets[t].unsqueeze(-1), 0.0, h)
            # the member's step through the all-members path, the other members fed the same inputs
            out, hidden = net.step(x[t].expand(members, -1, -1), rows[t].expand(members, -1), h.expand(members, -1, -1))
            outs.append(out[member])
            h = hidden[member]
        torch.testing.assert_close(
            net.sequence(member, x, rows, start, resets), torch.stack(outs), rtol=1e-5, atol=1e-6
        )
    with pytest.raises(ValueError, match="recurrent"):
        net(x[0].expand(members, -1, -1), rows[0].expand(members, -1))


def test_a_recurrent_actor_needs_and_returns_a_hidden_state():
    actor = Actor(
        members=1,
        n_agents=2,
        obs_dim=5,
        action_space=gym.spaces.Discrete(3),
        embeddings=torch.randn(3, 2),
        hidden=8,
        obs_norm="none",
        log_std_init=0.0,
        recurrent=True,
    )
    obs, rows = torch.randn(4, 2, 5), torch.zeros(4, dtype=torch.long)
    with pytest.raises(ValueError, match="hidden"):
        actor.act(obs, rows)
    hidden = actor.initial_hidden(4)
    assert hidden.shape == (4, 2, 8) and not hidden.any()
    _, _, after = actor.act(obs, rows, hidden=hidden)
    assert after.shape == (4, 2, 8) and after.abs().sum() > 0
    _, _, again = actor.act(obs, rows, hidden=after)
    assert not torch.allclose(after, again)  # the state carries memory: the same input moves it on
    feedforward = Actor(
        members=1,
        n_agents=2,
        obs_dim=5,
        action_space=gym.spaces.Discrete(3),
        embeddings=torch.randn(3, 2),
        hidden=8,
        obs_norm="none",
        log_std_init=0.0,
    )
    assert feedforward.initial_hidden(4) is None and feedforward.act(obs, rows)[2] is None


def test_chunks_cut_every_env_into_consecutive_steps_with_padding_and_resets(random_rollout):
    buffer, _, _ = random_rollout(steps=7, envs=2, agents=2)
    buffer.hidden = torch.randn(7, 2, 2, 3).numpy()
    buffer.done[:] = False
    buffer.done[1, 0] = True  # env 0's episode ends with step 1, inside its first chunk
    buffer.done[2, 1] = True  # env 1's with step 2, the last of its first chunk
    rollout = buffer.rollout()
    seq = Sequences.of(rollout, rollout.obs, torch.zeros(7, 2, 2), 3)
    assert seq.count == 3 * 2 and seq.length == 3  # ceil(7 / 3) chunks per env
    t = torch.arange(7.0).unsqueeze(1).expand(7, 2) + 100 * torch.arange(2.0)  # step index + 100 * env
    cut = chunked(t, 3)
    assert cut[:, 0].tolist() == [0, 1, 2] and cut[:, 1].tolist() == [100, 101, 102] and cut[:, 4].tolist() == [6, 0, 0]
    assert seq.active[1:, 4].sum() == 0 and seq.active[1:, 5].sum() == 0  # padding never counts
    assert seq.resets[..., 0].nonzero().tolist() == [
        [2, 0]
    ]  # env 0, chunk 0, before step 2; env 1's ends at a chunk boundary
    torch.testing.assert_close(seq.hidden, rollout.hidden[[0, 0, 3, 3, 6, 6], [0, 1, 0, 1, 0, 1]])
    assert seq.minibatches(6, torch.Generator().manual_seed(0))[0].numel() == 2  # 6 sequences x 3 steps in 6-step sets
    merged = seq.take(torch.tensor([1, 4])).merged()
    assert merged.obs.shape == (3, 4, rollout.obs.shape[-1]) and merged.hidden.shape == (4, 3)


@pytest.mark.parametrize("cls,algo", [(MAPPO, "mappo-lag"), (HAPPO, "happo-lag")])
def test_the_chunked_update_moves_the_actor_and_keeps_its_statistics(random_rollout, cls, algo):
    torch.manual_seed(0)
    buffer, space, embeddings = random_rollout(steps=10, envs=4, agents=2)
    config = TrainConfig(
        algo=algo,
        minibatch_size=10,
        ppo_epochs=2,
        actor_lr=3e-3,
        recurrent=True,
        chunk_length=4,
        torch_threads=1,
        obs_norm="layer",
    )  # no running normaliser: the check below prepares the inputs after the update
    learner = cls(config, n_agents=2, obs_dim=6, state_dim=7, action_space=space, embeddings=embeddings)
    buffer.hidden = torch.zeros(10, 4, 2, config.hidden).numpy()
    before = [p.detach().clone() for p in learner.actor.parameters()]
    stats = learner.update(buffer.rollout(), torch.ones(2).numpy(), torch.Generator().manual_seed(0))
    assert all(not torch.equal(a, p) for a, p in zip(before, learner.actor.parameters()))  # the GRU's weights too
    assert stats.actor.epochs == 2 and stats.actor.approx_kl > 0 and 0 <= stats.actor.clipfrac <= 1
    assert all(torch.isfinite(torch.tensor(v)) for v in (stats.actor.policy_loss, stats.actor.entropy))
    if cls is HAPPO:  # agent 2's factor is agent 1's ratio under its updated actor, in the chunks' layout
        first, second = learner.last_order
        rollout = buffer.rollout()
        seq = Sequences.of(rollout, learner.actor.net.prepare(rollout.obs), torch.zeros(10, 4, 2), 4).agent(first)
        with torch.no_grad():
            new = learner.actor.dist_sequence(first, seq.obs, seq.rows, seq.hidden, seq.resets, prepared=True).log_prob(
                seq.actions
            )
        ratio = torch.where(seq.active, (new - seq.old_log_prob).exp(), 1.0)
        assert torch.equal(learner.last_factors[0], torch.ones(4, 3 * 4))
        torch.testing.assert_close(learner.last_factors[1], ratio, rtol=1e-5, atol=1e-6)
        assert not torch.allclose(ratio, torch.ones_like(ratio))


def test_chunk_length_must_be_positive():
    with pytest.raises(ConfigError, match="--chunk-length"):
        TrainConfig(recurrent=True, chunk_length=0)
