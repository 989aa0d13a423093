"""Recurrent training end to end: hidden states stored per step and reset at episode ends, the
chunked re-evaluation reproducing the rollout's log-probabilities, short MAPPO and HAPPO runs on
grid and goal envs, GIFs, and old checkpoints refused."""

import numpy as np
import pytest
import torch

from smallctl.core.errors import ArtifactError
from smallctl.core.workspace import Workspace
from smallctl.rl.algos.buffer import Sequences
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.algos.losses import ppo_clip_loss
from smallctl.rl.train.checkpoint import load_checkpoint
from smallctl.rl.train.evaluate import render_episode
from smallctl.rl.train.trainer import Trainer
from smallctl.runs.train import resume_training, start_training


def _config(env, algo, **fields):
    return TrainConfig(
        **{
            "env": env,
            "algo": algo,
            "seed": 0,
            "steps": 10**6,
            "num_envs": 6,
            "rollout_steps": 40,
            "minibatch_size": 120,
            "actor_lr": 1e-3,
            "recurrent": True,
            "chunk_length": 10,
            "torch_threads": 1,
            **fields,
        }
    )


def _collect(trainer):
    trainer.collect_rollout()
    return trainer.buffer.rollout()


def test_the_hidden_state_is_stored_per_step_and_reset_at_episode_ends(shortcut_env, cost_model_for):
    trainer = Trainer(_config(shortcut_env, "mappo", rollout_steps=100), cost_model_for(shortcut_env))
    rollout = _collect(trainer)
    done, hidden = rollout.done, rollout.hidden
    assert done.any() and hidden.shape == (100, 6, 2, trainer.config.hidden)
    assert not hidden[0].any()  # the run starts from zeros
    after_done = hidden[1:][done[:-1]]
    assert after_done.numel() > 0 and not after_done.any()  # the step after an episode's end starts from zeros
    running = hidden[1:][~done[:-1]]
    assert (running.abs().sum(-1) > 0).all()  # everywhere else the state carries on
    carried = torch.from_numpy(trainer.carry.hidden)
    assert torch.equal(carried[done[-1]], torch.zeros_like(carried[done[-1]])) and carried[~done[-1]].abs().sum() > 0


@pytest.mark.parametrize("algo", ["mappo", "happo-lag"])
def test_the_chunked_re_evaluation_reproduces_the_rollouts_log_probabilities(shortcut_env, cost_model_for, algo):
    trainer = Trainer(_config(shortcut_env, algo, rollout_steps=100, chunk_length=7), cost_model_for(shortcut_env))
    trainer.train_iteration()  # trained weights and normalisers, a carried hidden state
    rollout = _collect(trainer)
    assert rollout.done.any()
    actor = trainer.learner.actor
    obs = actor.net.prepare(rollout.flat("obs")).reshape(*rollout.active.shape, -1)
    sequences = Sequences.of(rollout, obs, torch.randn(rollout.active.shape), trainer.config.chunk_length)
    with torch.no_grad():
        for member in range(actor.members):
            s = sequences.merged() if actor.members == 1 else sequences.agent(member)
            log_prob = actor.dist_sequence(member, s.obs, s.rows, s.hidden, s.resets, prepared=True).log_prob(s.actions)
            torch.testing.assert_close(log_prob[s.active], s.old_log_prob[s.active], rtol=0, atol=1e-6)
            _, info = ppo_clip_loss(log_prob, s.old_log_prob, s.advantages, s.active, trainer.config.clip)
            assert info.approx_kl.item() < 1e-10 and info.clipfrac.item() == 0.0  # ratio 1 before any update


@pytest.mark.parametrize("algo", ["mappo", "happo"])
def test_recurrent_runs_train_on_grid_onepath(tmp_path, cost_model_for, algo):
    config = _config("grid-onepath", algo, steps=3 * 6 * 40, eval_episodes=2)
    result = start_training(config, Workspace(tmp_path), cost_model=cost_model_for("grid-onepath"))
    assert result.iterations == 3 and np.isfinite(result.last["approx_kl"]) and result.last["epochs"] >= 1
    assert np.isfinite(result.evaluation["reward"])
    state = load_checkpoint(result.checkpoint)
    assert any(".gru." in k for k in state["learner"]) and state["carry"]["hidden"].shape == (6, 2, config.hidden)


@pytest.mark.parametrize("algo", ["mappo-lag", "happo-lag"])
def test_recurrent_runs_train_on_a_goal_env(tmp_path, cost_model_for, algo):
    config = _config(
        "goal-point-easy", algo, steps=2 * 4 * 40, num_envs=4, eval_episodes=2, env_kwargs={"max_steps": 30}
    )
    result = start_training(config, Workspace(tmp_path), cost_model=cost_model_for("goal-point-easy"))
    assert result.iterations == 2 and np.isfinite(result.last["policy_loss"]) and np.isfinite(result.last["approx_kl"])
    assert result.last["episodes"] > 0 and np.isfinite(result.evaluation["reward"])


def test_a_recurrent_actor_renders_a_gif(tmp_path, shortcut_env, cost_model_for):
    model = cost_model_for(shortcut_env)
    trainer = Trainer(_config(shortcut_env, "happo"), model)
    steps = render_episode(
        trainer.learner.actor,
        trainer.config,
        constraint=model.constraints[0],
        row=0,
        seed=0,
        path=tmp_path / "episode.gif",
        pass_constraint=True,
    )
    assert steps > 0 and (tmp_path / "episode.gif").stat().st_size > 0


def test_a_checkpoint_of_the_previous_format_refuses_to_resume(tmp_path, shortcut_env, cost_model_for):
    workspace, model = Workspace(tmp_path), cost_model_for(shortcut_env)
    result = start_training(_config(shortcut_env, "mappo", steps=240), workspace, cost_model=model)
    state = torch.load(result.checkpoint, weights_only=True)
    torch.save({**state, "format": 4}, result.checkpoint)
    with pytest.raises(ArtifactError, match="has format 4, this smallctl reads format 5 only") as refused:
        resume_training(result.run, workspace, steps=480, cost_model=model)
    assert "\n" not in str(refused.value)
