"""Training configuration: the six algorithms and every hyperparameter, with its default.

Defaults follow the SMALL paper's Table 2 (Appendix E) where it gives one: hidden 64, gamma
0.95, 5 PPO epochs, actor lr 9e-5, critic lr 3e-4, batch (minibatch) 1024, 100 steps per
update, evaluation every 1000 iterations on 10 episodes. The rest follow MAPPO's published
defaults (clip 0.2, Huber delta 10, gradient-norm clip 10, GAE lambda 0.95).

The multipliers follow SafePO's and OmniSafe's Lagrangian (``PRESETS["paper"]`` holds the
paper's: initial λ 0.78, Lagrangian lr 1e-5, a PID update, layer-normalised inputs). Each λ_i
starts at 0 and takes one Adam step of about ``lambda_lr`` per iteration towards the env's
budget per agent and episode (:attr:`~smallctl.envs.registry.EnvSpec.cost_budget`, 1% of an
episode's steps), so its step does not depend on the cost's scale; it is bounded by
``lambda_max`` and the penalty is scaled by 1/(1+λ_i) (``penalty_scaling``). A_r and each
A_c^i are normalised apart (``cost_adv_norm standard``), so λ_i weighs the penalty against the
reward.

Every field is a :func:`~smallctl.core.config.setting` with its default, help and rule;
``smallctl train`` builds one CLI option per field from it and the sweep spec reads its
``[train]`` tables against it, so the dataclass is the one place defaults are written.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

from smallctl.core.config import POSITIVE, at_least, choices, from_mapping, invalid, one_of, setting, validate, within
from smallctl.core.errors import ConfigError
from smallctl.envs.registry import cost_budget

ObsNorm = Literal["running", "layer", "none"]
OBS_NORMS: tuple[str, ...] = choices(ObsNorm)
"""The values of ``obs_norm``: how a network transforms its input before the first layer, by
a running mean/std per feature (:class:`~smallctl.rl.algos.normalizer.InputNormalizer`), a
per-sample layer norm without affine parameters, or not at all."""

LambdaUpdate = Literal["adam", "pid"]
LAMBDA_UPDATES: tuple[str, ...] = choices(LambdaUpdate)
"""The values of ``lambda_update`` (see :mod:`smallctl.rl.algos.lagrange`)."""

CostAdvNorm = Literal["combined", "center", "standard"]
COST_ADV_NORMS: tuple[str, ...] = choices(CostAdvNorm)
"""The values of ``cost_adv_norm`` (see :func:`smallctl.rl.algos.lagrange.actor_advantage`)."""

Backbone = Literal["mappo", "happo"]
"""How the actors are updated: one actor shared by all agents, all updated at once (MAPPO), or
one actor per agent, updated in a random order with the factor M (HAPPO)."""

CostSource = Literal["none", "ground-truth", "predicted"]
"""Which cost an algorithm's cost critics and multipliers learn from."""


@dataclass(frozen=True)
class AlgoSpec:
    """What an ``--algo`` name means.

    Attributes:
        name: The name users pass, e.g. ``"small-happo"``.
        backbone: ``"mappo"`` (one actor shared by all agents, all updated at once) or
            ``"happo"`` (one actor per agent, updated in a random order with the factor M).
        cost: Which cost the cost critics and multipliers learn from: ``"none"`` (no cost
            critic, no multiplier), ``"ground-truth"`` (the env's cost: the oracle baselines)
            or ``"predicted"`` (the language cost table: SMALL).
    """

    name: str
    backbone: Backbone
    cost: CostSource

    @property
    def lagrangian(self) -> bool:
        """Whether the algorithm has cost critics and Lagrange multipliers."""
        return self.cost != "none"

    @property
    def reads_cost_table(self) -> bool:
        """Whether training reads ĉ from the language cost table (SMALL's algorithms)."""
        return self.cost == "predicted"


ALGOS: dict[str, AlgoSpec] = {
    spec.name: spec
    for spec in (
        AlgoSpec("mappo", "mappo", "none"),
        AlgoSpec("happo", "happo", "none"),
        AlgoSpec("mappo-lag", "mappo", "ground-truth"),
        AlgoSpec("happo-lag", "happo", "ground-truth"),
        AlgoSpec("small-mappo", "mappo", "predicted"),
        AlgoSpec("small-happo", "happo", "predicted"),
    )
}
"""The algorithms ``--algo`` accepts."""


def algo_spec(name: str) -> AlgoSpec:
    """The spec of algorithm ``name``; an unknown name is a one-line ConfigError."""
    try:
        return ALGOS[name]
    except KeyError:
        raise ConfigError(f"unknown algorithm {name!r}", f"pass --algo with one of: {', '.join(ALGOS)}") from None


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run. See each field's ``metadata["help"]``.

    Derived sizes (:attr:`batch_steps`, :attr:`iterations`) are properties, computed from the
    fields, never stored.
    """

    env: str = setting("grid-onepath", "Env id (see 'smallctl envs') or module:factory of any PettingZoo ParallelEnv.")
    algo: str = setting("mappo", "Algorithm: mappo, happo, mappo-lag, happo-lag, small-mappo or small-happo.")
    seed: int = setting(0, "Seed of everything: networks, action sampling, env episodes, constraint draws.")
    steps: int = setting(
        2_000_000, "Total env steps to train for (one step of all agents of one env counts once).", rule=at_least(1)
    )
    num_envs: int = setting(64, "Envs stepped together in one batch during rollouts.", rule=at_least(1))
    n_agents: int = setting(
        2, "Number of agents, passed to smallctl's envs (module:factory envs take --env-kwargs).", rule=at_least(1)
    )
    env_kwargs: dict[str, Any] = setting(None, "Extra keyword arguments for the env, as a JSON object.")
    native_batch: bool = setting(
        True, "Use the env's native array-batched form when it has one (else N copies of the ParallelEnv)."
    )
    rollout_steps: int = setting(
        100, "Steps each env takes per iteration (paper: 'steps per update' 100).", rule=at_least(1)
    )
    minibatch_size: int = setting(
        1024, "Env steps per minibatch (all agents of each step; paper 'batch size' 1024).", rule=at_least(1)
    )
    ppo_epochs: int = setting(
        5, "Passes over each iteration's data for every actor and critic (paper: 5).", rule=at_least(1)
    )
    target_kl: float | None = setting(
        None,
        "Stop an iteration's actor passes early once a pass's mean approx_kl exceeds 1.5 times this (none: always "
        "--ppo-epochs passes).",
        rule=POSITIVE,
        example=0.02,
    )
    hidden: int = setting(64, "Width of the two hidden layers of every actor and critic (paper: 64).", rule=at_least(1))
    gamma: float = setting(0.95, "Discount factor (paper: 0.95).", rule=within(0, 1, low_open=True))
    gae_lambda: float = setting(0.95, "GAE lambda.", rule=within(0, 1))
    cost_gamma: float | None = setting(
        None,
        "Discount of the cost critics and cost advantages (Safety Starter Agents' cost_gamma); default: --gamma.",
        rule=within(0, 1, low_open=True),
        example=0.9,
    )
    cost_gae_lambda: float | None = setting(
        None,
        "GAE lambda of the cost advantages (Safety Starter Agents' cost_lam); default: --gae-lambda.",
        rule=within(0, 1),
        example=0.8,
    )
    actor_lr: float = setting(9e-5, "Adam learning rate of the actors (paper: 9e-5).")
    critic_lr: float = setting(3e-4, "Adam learning rate of the reward and cost critics (paper: 3e-4).")
    adam_eps: float = setting(1e-5, "Adam epsilon.")
    clip: float = setting(0.2, "PPO ratio clip.")
    value_clip: float = setting(0.2, "Clip of the change of a critic's (normalised) prediction in the value loss.")
    huber_delta: float = setting(10.0, "Delta of the Huber value loss.")
    entropy_coef: float = setting(0.01, "Weight of the entropy bonus in the actor loss.")
    max_grad_norm: float = setting(10.0, "Gradient-norm clip of every optimiser step.")
    value_norm: bool = setting(True, "Normalise each critic's targets with its own running mean and variance.")
    value_norm_beta: float = setting(0.99999, "Decay of the value normalisers' running statistics.")
    adv_norm: bool = setting(True, "Normalise the actor advantage over the active agents of each iteration.")
    obs_norm: ObsNorm = setting(
        "running",
        "How observations and states enter the first layer: running (per-feature running mean/std, clipped to "
        "±10), layer (per-sample layer norm) or none.",
        rule=one_of(OBS_NORMS),
    )
    onehot_codes: bool = setting(
        True,
        "One-hot encode the observation entries the env declares as codes (LaMaSafe-Grid's view: object, colour, "
        "state), as minigrid's one-hot wrappers do.",
    )
    recurrent: bool = setting(
        False,
        "Give the actor a GRU cell after its first hidden layer (rMAPPO's recurrent policy), with a hidden state "
        "per env and agent, reset at episode ends; the critics stay feedforward (the global state is Markov).",
    )
    chunk_length: int = setting(
        10,
        "With --recurrent, the steps per chunk of the actor update's truncated backpropagation through time "
        "(rMAPPO's data chunk length 10).",
        rule=at_least(1),
    )
    log_std_init: float = setting(-0.5, "Initial log standard deviation of Gaussian (Box) actions.")
    cost_adv_norm: CostAdvNorm = setting(
        "standard",
        "With --adv-norm, how the actor advantage combines A_r and agent i's cost advantage A_c^i: combined "
        "(normalise A_r - λ_i A_c^i), center (N(A_r) - λ_i (A_c^i - its mean)) or standard (N(A_r) - λ_i "
        "N(A_c^i)).",
        rule=one_of(COST_ADV_NORMS),
    )
    penalty_scaling: bool = setting(
        True,
        "Divide each agent's actor advantage by 1 + λ_i, so the policy step stays bounded however large λ_i grows "
        "(the reward and cost terms then weigh 1/(1+λ_i) and λ_i/(1+λ_i)).",
    )
    lambda_update: LambdaUpdate = setting(
        "adam",
        "How each multiplier λ_i follows the budget: adam (gradient ascent on the Lagrangian with Adam, a step of "
        "about --lambda-lr whatever the cost's scale, as SafePO and OmniSafe) or pid (the PID Lagrangian, "
        "--lambda-lr as its integral gain).",
        rule=one_of(LAMBDA_UPDATES),
    )
    lambda_init: float = setting(
        0.0,
        "Initial Lagrange multiplier of every agent: the budget raises it when the costs exceed it (paper "
        "'Lagrangian coef': 0.78).",
    )
    lambda_lr: float = setting(
        0.035,
        "Step size of the multiplier update: Adam's learning rate with --lambda-update adam (OmniSafe's 0.035), "
        "the integral gain K_i of λ_i <- max(0, λ_i + K_i (J_c^i - d)) with pid (paper 'Lagrangian lr': 1e-5).",
    )
    pid_kp: float = setting(
        0.0,
        "With --lambda-update pid, the proportional gain K_p: adds K_p (J_c^i - d) to λ_i (0: plain gradient ascent).",
    )
    pid_kd: float = setting(
        0.0,
        "With --lambda-update pid, the derivative gain K_d: adds K_d max(0, rise of J_c^i since the last update) "
        "to λ_i.",
    )
    lambda_max: float = setting(
        10.0,
        "Upper bound of every multiplier λ_i (and of the PID's integral term); with --penalty-scaling, 10 lets the "
        "cost term weigh up to 10/11 of the advantage.",
    )
    cost_limit: float | None = setting(
        None,
        "Cost budget d per agent and episode in the multiplier update; default: the env's own (a violation on 1% "
        "of an episode's steps: goal 10, grid-random 3; grid-onepath 0).",
    )
    cost_variant: str = setting(
        "full",
        "Cost-table variant: full, or ablations joined by '+': no-verify, no-finetune, no-condense, no-descriptor.",
    )
    train_split: str = setting("train", "Constraint split each training episode samples its constraint from.")
    eval_split: str = setting("test", "Constraint split evaluation episodes sample from.")
    eval_interval: int = setting(
        1000, "Iterations between evaluations (paper: 1000); the last iteration always evaluates.", rule=at_least(1)
    )
    eval_episodes: int = setting(10, "Deterministic episodes per evaluation (paper: 10).", rule=at_least(1))
    checkpoint_interval: float = setting(
        300.0, "Seconds between checkpoints; one is also written at the end and on Ctrl-C."
    )
    keep_checkpoints: int = setting(3, "How many of the newest checkpoints to keep.", rule=at_least(1))
    torch_threads: int = setting(
        1,
        "Threads torch may use (torch.set_num_threads); one is fastest for these small networks on shared cores.",
        rule=at_least(1),
    )
    parallel_update: bool = setting(
        True, "Update the critics on a second thread while the actors update: the same result, sooner on two cores."
    )

    def __post_init__(self) -> None:
        if self.env_kwargs is None:
            object.__setattr__(self, "env_kwargs", {})
        if self.cost_limit is None:
            object.__setattr__(self, "cost_limit", cost_budget(self.env))
        algo_spec(self.algo)
        validate(self)
        if not 0 <= self.lambda_init <= self.lambda_max:
            raise invalid("--lambda-init", self.lambda_init, "in [0, --lambda-max]", 0.0)

    @property
    def spec(self) -> AlgoSpec:
        """The algorithm's :class:`AlgoSpec`."""
        return algo_spec(self.algo)

    @property
    def cost_discount(self) -> float:
        """The cost critics' discount: :attr:`cost_gamma`, else :attr:`gamma`."""
        return self.gamma if self.cost_gamma is None else self.cost_gamma

    @property
    def cost_trace(self) -> float:
        """The cost advantages' GAE lambda: :attr:`cost_gae_lambda`, else :attr:`gae_lambda`."""
        return self.gae_lambda if self.cost_gae_lambda is None else self.cost_gae_lambda

    @property
    def batch_steps(self) -> int:
        """Env steps per iteration: ``rollout_steps * num_envs``."""
        return self.rollout_steps * self.num_envs

    @property
    def iterations(self) -> int:
        """Iterations needed to reach ``steps`` env steps (the last one may overshoot)."""
        return math.ceil(self.steps / self.batch_steps)

    def as_dict(self) -> dict[str, Any]:
        """The config as a JSON-ready dict."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TrainConfig:
        """The inverse of :meth:`as_dict`; unknown keys are a ConfigError naming them."""
        return from_mapping(
            cls,
            values,
            what="training options",
            hint="this run was written by another smallctl version; start a new run",
        )

    @classmethod
    def from_preset(cls, name: str, **overrides: Any) -> TrainConfig:
        """The config of preset ``name`` (:data:`PRESETS`), with ``overrides`` on top; an unknown
        name is a one-line ConfigError."""
        return cls(**{**preset_values(name), **overrides})


PRESETS: dict[str, dict[str, Any]] = {
    "default": {},
    "paper": {
        # Table 2 of the paper (Appendix E).
        "hidden": 64,
        "gamma": 0.95,
        "ppo_epochs": 5,
        "actor_lr": 9e-5,
        "critic_lr": 3e-4,
        "minibatch_size": 1024,
        "rollout_steps": 100,
        "eval_interval": 1000,
        "eval_episodes": 10,
        "lambda_init": 0.78,
        "lambda_lr": 1e-5,
        # Not in the paper: the Lagrangian as this repository first implemented it, with the
        # normalisation of the combined advantage and no budget.
        "adv_norm": True,
        "cost_adv_norm": "combined",
        "penalty_scaling": False,
        "lambda_update": "pid",
        "pid_kp": 0.0,
        "pid_kd": 0.0,
        "lambda_max": 100.0,
        "cost_limit": 0.0,
        "obs_norm": "layer",
    },
}
"""Named sets of field values that ``smallctl train --preset NAME`` starts from (explicit
options win). ``default`` is the dataclass defaults; ``paper`` is the SMALL paper's Table 2
with the multiplier update the paper's numbers were first reproduced with here."""


def preset_values(name: str) -> dict[str, Any]:
    """The field values preset ``name`` sets; an unknown name is a one-line ConfigError."""
    try:
        return dict(PRESETS[name])
    except KeyError:
        raise ConfigError(f"unknown preset {name!r}", f"pass --preset with one of: {', '.join(PRESETS)}") from None
