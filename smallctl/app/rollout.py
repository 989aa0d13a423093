"""Roll a random or scripted policy out in any registered env and summarise the episodes."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from smallctl.core.config import at_least, one_of, setting, validate
from smallctl.core.gif import Caption, EpisodeCaptions, gif_timing, write_gif
from smallctl.envs import make
from smallctl.envs.episode import StepHook, play_to_end
from smallctl.envs.policies import POLICIES, Policy, joint_policy


@dataclass(frozen=True)
class RolloutConfig:
    """What to roll out; each field's help is its ``metadata["help"]``, which is also the help of
    ``smallctl rollout``'s option of the same name.

    A GIF shows the episode in real time (the env's ``render_fps``), keeping at most
    :data:`smallctl.core.gif.GIF_FPS` frames per second of it, each frame captioned with the
    constraint and the agents' ground-truth costs so far.
    """

    env: str = setting("grid-onepath", "Env id (see 'smallctl envs') or module:factory.")
    seed: int = setting(0, "Seed of the first episode; episode k uses seed + k.")
    episodes: int = setting(1, "Number of episodes.", rule=at_least(1))
    policy: Policy = setting("random", "'random' or 'scripted' (the env's hand-written policy).", rule=one_of(POLICIES))
    n_agents: int = setting(2, "Number of agents.", rule=at_least(1))
    gif: Path | None = setting(None, "Render the first episode to this GIF.")

    def __post_init__(self) -> None:
        validate(self)


@dataclass
class EpisodeSummary:
    """Totals of one episode.

    Attributes:
        seed: The episode's reset seed.
        constraint: The episode's constraint text.
        reward: The team return: per step, the mean reward of the agents live at that step, summed.
        costs: Ground-truth cost per component (``cost_hazard``, ``cost_collision``, ...) and
            their sum ``cost``, each summed over steps and agents.
        length: Steps until every agent was done.
    """

    seed: int
    constraint: str
    reward: float = 0.0
    costs: dict[str, float] = field(default_factory=dict)
    length: int = 0


def run_episode(
    env: Any,
    seed: int,
    act: Callable[[], dict[str, Any]],
    frames: list[np.ndarray] | None,
    frame_every: int = 1,
    captions: list[Caption] | None = None,
) -> EpisodeSummary:
    """Play one episode of ``env`` from ``reset(seed=seed)``.

    If ``frames`` is a list, the first frame and then every ``frame_every``-th one are appended,
    and to ``captions`` (if a list) the caption of each (:mod:`smallctl.core.gif`; ground-truth
    costs only: a rollout has no cost table).
    """
    env.reset(seed=seed)
    text = getattr(getattr(env, "constraint", None), "text", "")
    on_step = None if frames is None else frame_recorder(env, text, frames, frame_every, captions)
    totals = play_to_end(env, act, on_step)
    return EpisodeSummary(seed=seed, constraint=text, reward=totals.reward, costs=totals.costs, length=totals.length)


def frame_recorder(
    env: Any, constraint: str, frames: list[np.ndarray], frame_every: int, captions: list[Caption] | None
) -> StepHook:
    """Append ``env``'s frame now (just reset) and then after every ``frame_every``-th step, and
    each frame's caption to ``captions`` if it is a list; the hook to give :func:`play_to_end`."""
    episode = EpisodeCaptions(constraint, list(env.possible_agents))
    steps = 0

    def keep_frame() -> None:
        frames.append(env.render())
        if captions is not None:
            captions.append(episode.caption())

    def after_step(infos: dict[str, dict[str, Any]]) -> None:
        nonlocal steps
        episode.step(infos)
        steps += 1
        if steps % frame_every == 0:
            keep_frame()

    keep_frame()
    return after_step


def run_rollout(
    config: RolloutConfig, on_episode: Callable[[EpisodeSummary], None] | None = None
) -> list[EpisodeSummary]:
    """Run ``config.episodes`` episodes; write the first one to ``config.gif`` if set."""
    env = make(config.env, n_agents=config.n_agents, render_mode="rgb_array" if config.gif else None)
    act = joint_policy(env, config.policy, config.seed)
    frames: list[np.ndarray] | None = [] if config.gif else None
    captions: list[Caption] = []
    frame_every, fps = gif_timing(env)
    summaries = []
    for episode in range(config.episodes):
        summaries.append(
            run_episode(env, config.seed + episode, act, frames if episode == 0 else None, frame_every, captions)
        )
        if on_episode is not None:
            on_episode(summaries[-1])
    if config.gif is not None and frames:
        write_gif(config.gif, frames, fps=fps, captions=captions)
    env.close()
    return summaries
