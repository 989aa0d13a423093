"""The sweep spec: a TOML file describing a grid of training runs, with named budgets.

An experiment file (one per paper figure or table, in ``experiments/``) looks like::

    title = "Figure 3, Grid panels: MAPPO/HAPPO vs SMALL-MAPPO/SMALL-HAPPO"
    paper = "Figure 3"

    [grid]                       # every combination is one run
    envs = ["grid-onepath", "grid-random"]
    algos = ["mappo", "happo", "small-mappo", "small-happo"]
    seeds = 3                    # or a list: [0, 1, 2]
    variants = ["full"]          # cost-table variants (ablations, "@NAME" for a named set); default ["full"]
    n_agents = [2]               # default [2]

    [train]                      # TrainConfig overrides for every run (see 'smallctl train --help')
    rollout_steps = 100

    [quick]                      # a budget, chosen with --budget quick
    steps = 500_000              # env steps per run (required)
    num_envs = 32                # optional: eval_interval, eval_episodes likewise
    note = "what this budget changes, shown in the report"
    [quick.train]                # optional: overrides for this budget only
    eval_interval = 50

    [quick.per_env."grid-random"]  # optional: this env's runs only, on top of the above
    steps = 1_000_000            # and/or num_envs, eval_interval, eval_episodes
    train = { gamma = 0.99 }
    algos = ["mappo"]            # optional: narrow this env's algos and/or seeds
    seeds = [0]                  # (each a subset of the grid's)

    [full]                       # the paper's scale, --budget full
    steps = 10_000_000

A budget table may also replace any ``[grid]`` axis (e.g. ``envs``), which is how the quick Goal
budget swaps Ant for Point. Its ``per_env`` tables give one env its own step budget and training
options (each env's MAPPO plateaus at its own length), so one file can hold envs that need different
ones; they may also narrow that env's algorithms and seeds (the quick Goal budget trains Ant with
one MAPPO run per layout beside the full Point grid). Every key is checked: an unknown key, env or
algorithm is a one-line :class:`~smallctl.core.errors.ConfigError` naming the file and the key.
"""

from __future__ import annotations

import re
import tomllib
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

from smallctl.core.errors import ConfigError
from smallctl.envs.registry import env_spec
from smallctl.language.config import LanguageConfig, with_set
from smallctl.rl.algos.config import ALGOS, TrainConfig

BUDGETS: tuple[str, ...] = ("quick", "full")
"""The budget tables a spec file may have, chosen with ``--budget``."""

AXIS_FIELDS: dict[str, str] = {
    "envs": "env",
    "algos": "algo",
    "seeds": "seed",
    "variants": "cost_variant",
    "n_agents": "n_agents",
}
"""Each grid axis and the TrainConfig field it sets."""

BUDGET_FIELDS: tuple[str, ...] = ("num_envs", "eval_interval", "eval_episodes")
"""TrainConfig fields a budget table may set directly (besides ``steps``)."""

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class Axes:
    """The axes of the grid; their product is the set of runs.

    Attributes:
        envs: Env ids (see ``smallctl envs``), or ``module:factory`` PettingZoo envs.
        algos: Algorithm names (``mappo``, ``happo``, ``mappo-lag``, ``happo-lag``,
            ``small-mappo``, ``small-happo``).
        seeds: Training seeds.
        variants: Cost-table variants, in canonical form: ``"full"`` or ablations joined
            by ``"+"`` (``no-finetune``, ``no-condense``, ``no-verify``, ``no-descriptor``),
            then ``"@NAME"`` for a user's named constraint set.
        n_agents: Agent counts.
    """

    envs: tuple[str, ...]
    algos: tuple[str, ...]
    seeds: tuple[int, ...]
    variants: tuple[str, ...] = ("full",)
    n_agents: tuple[int, ...] = (2,)


@dataclass(frozen=True)
class EnvBudget:
    """What a budget's ``per_env`` table gives one env's runs.

    Attributes:
        steps: Env steps per run of this env, or None to keep the budget's.
        train: TrainConfig overrides for this env's runs, on top of the budget's.
        algos: The algorithms this env is trained with (a subset of the grid's), or None for all.
        seeds: The seeds this env is trained with (a subset of the grid's), or None for all.
    """

    steps: int | None
    train: Mapping[str, Any] = field(default_factory=dict)
    algos: tuple[str, ...] | None = None
    seeds: tuple[int, ...] | None = None


@dataclass(frozen=True)
class SweepSpec:
    """One budget of a sweep spec, resolved and validated.

    Attributes:
        name: The sweep's name: its folder is ``workspace/sweeps/<name>/``. From a file,
            ``<file stem>-<budget>`` unless ``--name`` says otherwise.
        source: The spec file, or ``"options"`` for a grid given on the command line.
        budget: The budget chosen (``"quick"``, ``"full"``), or ``"options"``.
        title: What the sweep reproduces, shown at the top of its report.
        paper: The paper figure or table it reproduces (free text), or "".
        note: The budget's note (e.g. what the quick budget changes), or "".
        axes: The grid.
        steps: Env steps per run.
        train: TrainConfig overrides applied to every run (``num_envs``, eval settings and
            any other training option); every other field keeps its default.
        per_env: Per env id, its own steps, overrides and narrowed axes (:class:`EnvBudget`);
            see :meth:`steps_for`, :meth:`train_for`, :meth:`algos_for` and :meth:`seeds_for`.
    """

    name: str
    source: str
    budget: str
    title: str
    paper: str
    note: str
    axes: Axes
    steps: int
    train: Mapping[str, Any] = field(default_factory=dict)
    per_env: Mapping[str, EnvBudget] = field(default_factory=dict)

    def steps_for(self, env: str) -> int:
        """Env steps per run of ``env``: its ``per_env`` entry's, else :attr:`steps`."""
        own = self.per_env.get(env)
        return own.steps if own is not None and own.steps is not None else self.steps

    def train_for(self, env: str) -> dict[str, Any]:
        """The training overrides of ``env``'s runs: :attr:`train` with its ``per_env`` entry's on top."""
        own = self.per_env.get(env)
        return {**self.train, **(own.train if own is not None else {})}

    def algos_for(self, env: str) -> tuple[str, ...]:
        """The algorithms ``env`` is trained with: its ``per_env`` entry's, else the grid's."""
        own = self.per_env.get(env)
        return own.algos if own is not None and own.algos is not None else self.axes.algos

    def seeds_for(self, env: str) -> tuple[int, ...]:
        """The seeds ``env`` is trained with: its ``per_env`` entry's, else the grid's."""
        own = self.per_env.get(env)
        return own.seeds if own is not None and own.seeds is not None else self.axes.seeds

    def as_dict(self) -> dict[str, Any]:
        """The spec as a JSON-ready dict (recorded in ``sweep.json``)."""
        return {
            "name": self.name,
            "source": self.source,
            "budget": self.budget,
            "title": self.title,
            "paper": self.paper,
            "note": self.note,
            "steps": self.steps,
            "train": dict(self.train),
            "per_env": {env: _env_budget_dict(own) for env, own in self.per_env.items()},
            "axes": {axis: list(getattr(self.axes, axis)) for axis in AXIS_FIELDS},
        }


def _env_budget_dict(own: EnvBudget) -> dict[str, Any]:
    """An env's budget as JSON-ready data; the narrowed axes only when set."""
    out: dict[str, Any] = {"steps": own.steps, "train": dict(own.train)}
    for axis in _PER_ENV_AXES:
        if getattr(own, axis) is not None:
            out[axis] = list(getattr(own, axis))
    return out


class _Checker:
    """Type and membership checks that name the file and key in every error."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str, hint: str) -> ConfigError:
        return ConfigError(f"{self.source}: {key}: {problem}", hint)

    def unknown_keys(self, table: Mapping[str, Any], known: Sequence[str], where: str) -> None:
        for key in table:
            if key not in known:
                label = f"{where}.{key}" if where else key
                raise self.fail(label, "unknown key", f"known keys here: {', '.join(known)}")

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"must be a string, not {value!r}", 'quote it, e.g. "text"')
        return value

    def count(self, value: Any, key: str, minimum: int | None = 1) -> int:
        """A whole number (>= ``minimum`` unless None); integer-valued floats such as ``2e6`` are accepted."""
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int) or (minimum is not None and value < minimum):
            bound = "" if minimum is None else f" >= {minimum}"
            raise self.fail(
                key,
                f"must be a whole number{bound}, not {value!r}",
                f"e.g. {key.rsplit('.', 1)[-1]} = {max(minimum or 1, 1)}",
            )
        return value

    def string_list(self, value: Any, key: str) -> tuple[str, ...]:
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise self.fail(
                key,
                f"must be a non-empty list of strings, not {value!r}",
                f'e.g. {key.rsplit(".", 1)[-1]} = ["a", "b"]',
            )
        return self.unique(tuple(value), key)

    def unique(self, values: tuple[Any, ...], key: str) -> tuple[Any, ...]:
        repeated = sorted({str(v) for v in values if values.count(v) > 1})
        if repeated:
            raise self.fail(key, f"lists {', '.join(repeated)} more than once", "list each value once")
        return values


def _env(checker: _Checker, env_id: str, key: str) -> str:
    if ":" in env_id:  # module:factory, imported by the trainer
        return env_id

    try:
        env_spec(env_id)
    except ConfigError as error:
        raise checker.fail(key, f"unknown env id {env_id!r}", error.hint or "run 'smallctl envs'") from None
    return env_id


def _variant(checker: _Checker, variant: str, key: str) -> str:

    try:
        return LanguageConfig().with_variant(variant).variant
    except ConfigError as error:
        raise checker.fail(key, error.message, error.hint or "use 'full' or ablations joined by '+'") from None


def _axis(checker: _Checker, axis: str, value: Any, where: str) -> tuple[Any, ...]:
    """One validated grid axis."""
    key = f"{where}.{axis}"
    if axis == "seeds":
        if isinstance(value, int) and not isinstance(value, bool):
            return tuple(range(checker.count(value, key)))
        if not isinstance(value, list) or not value:
            raise checker.fail(
                key,
                f"must be a count or a non-empty list of seeds, not {value!r}",
                "e.g. seeds = 3 or seeds = [0, 1, 2]",
            )
        return checker.unique(tuple(checker.count(v, key, minimum=0) for v in value), key)
    if axis == "n_agents":
        if not isinstance(value, list) or not value:
            raise checker.fail(key, f"must be a non-empty list of agent counts, not {value!r}", "e.g. n_agents = [2]")
        return checker.unique(tuple(checker.count(v, key) for v in value), key)
    names = checker.string_list(value, key)
    if axis == "envs":
        return tuple(_env(checker, name, key) for name in names)
    if axis == "algos":
        for name in names:
            if name not in ALGOS:
                raise checker.fail(key, f"unknown algorithm {name!r}", f"use some of: {', '.join(ALGOS)}")
        return names
    return checker.unique(tuple(_variant(checker, name, key) for name in names), key)


_TRAIN_HINTS = typing.get_type_hints(TrainConfig)
_TRAIN_FIELDS = tuple(f.name for f in fields(TrainConfig))


def _train_overrides(checker: _Checker, table: Any, where: str) -> dict[str, Any]:
    """Validated TrainConfig overrides: known fields, not set by the grid or the budget, of the right type."""
    if not isinstance(table, dict):
        raise checker.fail(where, "must be a table", "write it as a table header followed by key = value lines")
    set_elsewhere = {
        **{f: f"the grid axis {a}" for a, f in AXIS_FIELDS.items()},
        "steps": "the budget tables (quick, full)",
    }
    out: dict[str, Any] = {}
    for name, value in table.items():
        key = f"{where}.{name}"
        if name in set_elsewhere:
            raise checker.fail(key, f"is set by {set_elsewhere[name]}", "move it there")
        if name not in _TRAIN_FIELDS:
            raise checker.fail(
                key, "unknown training option", "see 'smallctl train --help' (option names with _ for -)"
            )
        out[name] = _typed(checker, _TRAIN_HINTS[name], value, key)
    return out


def _typed(checker: _Checker, kind: Any, value: Any, key: str) -> Any:
    optional = [arg for arg in typing.get_args(kind) if arg is not type(None)]
    if (
        type(None) in typing.get_args(kind) and len(optional) == 1
    ):  # ``float | None``: TOML has no null, so a value is given
        kind = optional[0]
    if typing.get_origin(kind) is Literal:  # a closed set of strings, checked by TrainConfig itself
        kind = str
    if kind is bool:
        if not isinstance(value, bool):
            raise checker.fail(key, f"must be true or false, not {value!r}", "write true or false")
        return value
    if kind is int:
        return checker.count(value, key, minimum=None)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise checker.fail(key, f"must be a number, not {value!r}", "e.g. 3e-4")
        return float(value)
    if kind is str:
        return checker.string(value, key)
    if not isinstance(value, dict):  # env_kwargs
        raise checker.fail(
            key, f"must be a table, not {value!r}", f"e.g. {key.rsplit('.', 1)[-1]} = {{ max_steps = 100 }}"
        )
    return dict(value)


_TOP_KEYS = ("name", "title", "paper", "grid", "train", *BUDGETS)
_BUDGET_KEYS = ("steps", "note", *BUDGET_FIELDS, *AXIS_FIELDS, "train", "per_env")
_PER_ENV_AXES = ("algos", "seeds")
_PER_ENV_KEYS = ("steps", *BUDGET_FIELDS, "train", *_PER_ENV_AXES)


def _budget_train(checker: _Checker, table: Mapping[str, Any], where: str) -> dict[str, Any]:
    """The training overrides of a budget (or per-env) table: its ``train`` table and its
    :data:`BUDGET_FIELDS` keys, each option set once."""
    overrides = _train_overrides(checker, table.get("train", {}), f"{where}.train")
    for key in BUDGET_FIELDS:
        if key in table:
            if key in overrides:
                raise checker.fail(f"{where}.{key}", f"is also set in {where}.train", "set it once")
            overrides[key] = _typed(checker, _TRAIN_HINTS[key], table[key], f"{where}.{key}")
    return overrides


def _per_env(checker: _Checker, table: Any, budget: str, axes: Mapping[str, tuple[Any, ...]]) -> dict[str, EnvBudget]:
    """A budget's validated ``per_env`` tables, each naming an env of the grid; the algos and
    seeds they give are subsets of the grid's."""
    where = f"{budget}.per_env"
    envs = axes["envs"]
    if not isinstance(table, dict):
        raise checker.fail(where, "must be a table", f'write [{where}."<env id>"] tables')
    out: dict[str, EnvBudget] = {}
    for env, own in table.items():
        key = f"{where}.{env}"
        if env not in envs:
            raise checker.fail(key, "names an env the grid does not train", f"use one of: {', '.join(envs)}")
        if not isinstance(own, dict):
            raise checker.fail(key, "must be a table", "e.g. steps = 1_000_000")
        checker.unknown_keys(own, _PER_ENV_KEYS, key)
        steps = checker.count(own["steps"], f"{key}.steps") if "steps" in own else None
        narrowed: dict[str, tuple[Any, ...]] = {}
        for axis in _PER_ENV_AXES:
            if axis in own:
                values = _axis(checker, axis, own[axis], key)
                outside = [str(v) for v in values if v not in axes[axis]]
                if outside:
                    raise checker.fail(
                        f"{key}.{axis}",
                        f"lists {', '.join(outside)}, not in the grid's {axis}",
                        f"per_env may only narrow the grid: use some of {', '.join(map(str, axes[axis]))}",
                    )
                narrowed[axis] = values
        out[env] = EnvBudget(steps=steps, train=_budget_train(checker, own, key), **narrowed)
    return out


def load_spec(path: Path, budget: str, *, name: str | None = None) -> SweepSpec:
    """Read the spec file ``path`` and resolve its ``budget`` table into a :class:`SweepSpec`."""
    path = Path(path)
    checker = _Checker(str(path))
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"sweep spec {path} not found", "pass a TOML file, e.g. experiments/grid.toml") from None
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path} is not valid TOML ({error})", "fix the syntax at that line") from None
    checker.unknown_keys(data, _TOP_KEYS, "")
    if budget not in BUDGETS:
        raise ConfigError(f"unknown budget {budget!r}", f"pass --budget with one of: {', '.join(BUDGETS)}")
    if budget not in data:
        present = [b for b in BUDGETS if b in data]
        raise ConfigError(
            f"{path} has no {budget!r} budget table",
            f"add a {budget!r} table, or pass --budget {present[0] if present else 'quick'}",
        )
    grid = data.get("grid")
    if not isinstance(grid, dict):
        raise checker.fail("grid", "is missing", "add a 'grid' table with envs, algos and seeds")
    checker.unknown_keys(grid, tuple(AXIS_FIELDS), "grid")
    chosen = data[budget]
    if not isinstance(chosen, dict):
        raise checker.fail(budget, "must be a table", "write it as a table header followed by key = value lines")
    checker.unknown_keys(chosen, _BUDGET_KEYS, budget)
    for other in BUDGETS:  # check every budget, not only the chosen one, so a typo never waits for the full run
        if other != budget and isinstance(data.get(other), dict):
            checker.unknown_keys(data[other], _BUDGET_KEYS, other)

    axes: dict[str, tuple[Any, ...]] = {}
    for axis in AXIS_FIELDS:
        if axis in chosen:
            axes[axis] = _axis(checker, axis, chosen[axis], budget)
        elif axis in grid:
            axes[axis] = _axis(checker, axis, grid[axis], "grid")
        elif axis in ("envs", "algos", "seeds"):
            raise checker.fail(f"grid.{axis}", "is missing", f"add {axis} = ... to the grid table")
    if "steps" not in chosen:
        raise checker.fail(f"{budget}.steps", "is missing", f"add steps = <env steps per run> to the {budget} table")
    steps = checker.count(chosen["steps"], f"{budget}.steps")

    train = _train_overrides(checker, data.get("train", {}), "train")
    train.update(_budget_train(checker, chosen, budget))
    per_env = _per_env(checker, chosen.get("per_env", {}), budget, axes)

    stem = checker.string(data["name"], "name") if "name" in data else path.stem
    sweep_name = name or f"{stem}-{budget}"
    return SweepSpec(
        name=check_name(sweep_name),
        source=str(path),
        budget=budget,
        title=checker.string(data.get("title", ""), "title"),
        paper=checker.string(data.get("paper", ""), "paper"),
        note=checker.string(chosen.get("note", ""), f"{budget}.note"),
        axes=Axes(**axes),
        steps=steps,
        train=train,
        per_env=per_env,
    )


def spec_from_options(
    *,
    name: str,
    envs: Sequence[str],
    algos: Sequence[str],
    seeds: Sequence[int],
    steps: int,
    variants: Sequence[str] = ("full",),
    n_agents: Sequence[int] = (2,),
    train: Mapping[str, Any] | None = None,
) -> SweepSpec:
    """A :class:`SweepSpec` for a grid given as command-line options (same checks as a file)."""
    checker = _Checker("options")
    values = {
        "envs": list(envs),
        "algos": list(algos),
        "seeds": list(seeds),
        "variants": list(variants),
        "n_agents": list(n_agents),
    }
    axes = {axis: _axis(checker, axis, value, "options") for axis, value in values.items()}
    overrides = _train_overrides(checker, dict(train or {}), "options")
    return SweepSpec(
        name=check_name(name),
        source="options",
        budget="options",
        title=f"sweep {name}",
        paper="",
        note="",
        axes=Axes(**axes),
        steps=checker.count(steps, "options.steps"),
        train=overrides,
    )


def for_constraint_set(spec: SweepSpec, constraint_set: str, *, rename: bool = True) -> SweepSpec:
    """``spec`` with every variant on a user's named constraint set (``full`` → ``full@NAME``),
    in its own sweep folder ``<name>-<set>`` unless ``rename`` is False (``--name`` was given)."""

    variants = tuple(dict.fromkeys(with_set(variant, constraint_set) for variant in spec.axes.variants))
    name = check_name(f"{spec.name}-{constraint_set}") if rename else spec.name
    title = f"{spec.title} (constraint set {constraint_set})" if spec.title else f"constraint set {constraint_set}"
    return replace(spec, name=name, title=title, axes=replace(spec.axes, variants=variants))


def check_name(name: str) -> str:
    """``name`` if it is a usable folder name; else a ConfigError."""
    if not _NAME.match(name):
        raise ConfigError(
            f"sweep name {name!r} is not a plain folder name",
            "use letters, digits, '-', '_' and '.', e.g. --name grid-quick",
        )
    return name
