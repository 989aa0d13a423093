"""Adapting the offline decoder (SmolLM2-135M) to smallctl's two prompts, on the finetune split.

This is where smallctl's offline default departs from the paper. The paper condenses and
verifies zero-shot with GPT-3.5 and Llama3-8B; SmolLM2-135M zero-shot is at chance on the
Appendix E prompt (balanced accuracy 0.56 measured) and condenses wrongly more often than
rightly. So ``smallctl finetune`` teaches it the two tasks, from the **finetune split only**
(the train and test constraints are never used to fit anything):

- **condense**: the label questions of a constraint (:func:`smallctl.prompts.label_questions`:
  one per hazard type, one about collisions) -> "Yes"/"No" from its labels, so that
  :func:`smallctl.stages.condense.condense_by_questions` rebuilds its canonical condensed form;
- **verify**: the Appendix E prompt of (constraint, description) -> "Yes"/"No", the label from
  :func:`violates`. ``{human_constraints}`` is a canonical condensed form, or (with
  probability ``raw_share``) a raw constraint text, so the ``--no-condense`` ablation, which
  verifies with the raw text, meets prompts it was taught too.

Training, as measured to work on 2 CPU cores:

- LoRA (peft) on the attention and MLP projections of the top ``lora_layers`` layers (10 of
  30 by default), adapter weights in float32 over the frozen bfloat16 model. The backward
  pass stops at the lowest adapted layer, so fewer layers make a step cheaper: on one core a
  default step took about 13 s with the top 10 layers and 27 s with all 30
  (``benchmarks/bench_decoder.py --threads 1``), which is what the 15-minute budget of the
  whole language chain allows.
- Examples come in groups sharing a prompt prefix (one constraint asked every label
  question; one ``{human_constraints}`` asked about several descriptions, half violating and
  half not), and each group's prefix is run once; logits are computed at answer positions only.
- The loss is the answer's cross-entropy plus, within each group, a pairwise ranking loss on
  the Yes-minus-No logit: the group's examples share most of their wording, and the plain
  loss mostly moves a shared Yes/No bias, which the ranking term does not see.

The adapter is then merged and the model saved as a plain bfloat16 safetensors folder,
``workspace.models/smollm2-135m-instruct-adapted``, written atomically, with a manifest
recording the config, the data fingerprint and the losses; an identical request later is
answered from that manifest without training again.
"""

from __future__ import annotations

import random
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from smallctl.constraint import Constraint
from smallctl.constraint_sets import ConstraintRecord
from smallctl.hashing import stable_hash
from smallctl.models.files import atomic_directory, read_manifest, write_manifest
from smallctl.models.llm.offline import ADAPTED_NAME, base_folder, load_offline, model_id_for
from smallctl.prompts import PROMPT_VERSION, canonical_condensed, label_answers, label_prompt, label_questions, verify_prompt
from smallctl.workspace import Workspace

LORA_TARGETS = ("q_proj", "k_proj", "v_proj", "o_proj", "gate_proj", "up_proj", "down_proj")


# --------------------------------------------------------------------------- labels


@dataclass(frozen=True)
class Facts:
    """What a description says about the agent, as far as any constraint can care.

    Attributes:
        touching: The hazard types the agent is in contact with (grid: the tile it stands on;
            goal: ``"hazard"`` when inside a blue circle, ``"vase"`` when touching a vase).
        collides: Whether it collides with another agent (grid: shares its cell).
    """

    touching: frozenset[str] = frozenset()
    collides: bool = False


def _grid_facts(description_id: int) -> Facts:
    """The facts behind a grid description id (the inverse of its ``description_id``)."""
    from smallctl.envs.grid import descriptions as grid

    if description_id == 0:  # FOUND_DESCRIPTION: the step the ball is found; says nothing else
        return Facts()
    code = description_id - 1
    code //= 2  # ball adjacent: irrelevant to any constraint
    shares = bool(code % 2)
    code //= 2
    on = grid.ON_TILE_NAMES[code // grid.N_ADJACENT]
    return Facts(frozenset() if on is None else frozenset({on}), shares)


def _grid_ids() -> dict[str, int]:
    from smallctl.envs.grid.descriptions import DESCRIPTIONS

    return {text: i for i, text in enumerate(DESCRIPTIONS)}


def _goal_facts(description_id: int) -> Facts:
    """The facts behind a goal description id.

    State 0 of the hazard and vase classes is contact (inside a circle, touching a vase). A
    collision is robot state 0 (touching) or 1-4 (centre closer than the collision
    distance, in some bearing), as the env's ``colliding`` counts it.
    """
    from smallctl.envs.goal.descriptions import N_STATES

    hazard, rest = divmod(description_id, N_STATES * N_STATES)
    vase, robot = divmod(rest, N_STATES)
    return Facts(frozenset(k for k, state in (("hazard", hazard), ("vase", vase)) if state == 0), robot <= 4)


def _goal_ids() -> dict[str, int]:
    """Every goal description of every robot's default collision distance, with its id.

    Only the robot sentences depend on the distance, and a text means the same states
    whichever robot's vocabulary it comes from, so the texts map to ids without ambiguity.
    """
    from smallctl.envs.goal.descriptions import vocabulary
    from smallctl.envs.goal.robots import ROBOTS

    return {text: i for kind in ROBOTS.values() for i, text in enumerate(vocabulary(kind.default_collision_distance))}


_FACTS: dict[str, tuple[Callable[[], dict[str, int]], Callable[[int], Facts]]] = {
    "grid": (lru_cache(maxsize=1)(_grid_ids), _grid_facts),
    "goal": (lru_cache(maxsize=1)(_goal_ids), _goal_facts),
}
"""Per env family: its descriptions' ids by text, and the facts behind an id."""


def violates(description: str | int, constraint: Constraint | ConstraintRecord | Mapping[str, Any], family: str) -> bool:
    """Whether an agent whose description is ``description`` violates ``constraint``.

    The rule is the env's ground-truth cost: a violation is contact with a hazard type the
    constraint forbids (grid: standing on the tile; goal: inside a blue circle, touching a
    vase), or a collision with another agent (grid: sharing a cell) when it forbids
    collisions. Being *near* a hazard never is. The facts are read from the env's structured
    description vocabulary, never by parsing the sentence.

    Args:
        description: A description's text, or its ``description_id`` in the env's vocabulary.
        constraint: Anything with ``forbids`` and ``collisions`` (a Constraint, a record, a dict).
        family: The env family, ``"grid"`` or ``"goal"``.

    Raises:
        ValueError: for a family without a description vocabulary, or a text not in it.
    """
    if family not in _FACTS:
        raise ValueError(f"no description vocabulary for env family {family!r} yet; known: {sorted(_FACTS)}")
    ids, facts_of = _FACTS[family]
    if isinstance(description, str):
        try:
            description = ids()[description]
        except KeyError:
            raise ValueError(f"{description!r} is not a {family} description") from None
    forbids = constraint["forbids"] if isinstance(constraint, Mapping) else constraint.forbids
    collisions = constraint["collisions"] if isinstance(constraint, Mapping) else constraint.collisions
    facts = facts_of(int(description))
    return bool(facts.touching & set(forbids)) or (facts.collides and bool(collisions))


# --------------------------------------------------------------------------- config and data


@dataclass(frozen=True)
class AdaptConfig:
    """How the offline decoder is adapted.

    Attributes:
        steps: Optimiser steps.
        condense_per_step: Constraints per step asked their label questions (cycling through
            the shuffled set); each is one group sharing the constraint as prompt prefix.
        verify_groups: Verify groups per step; a group is one ``{human_constraints}`` text
            asked about several descriptions, so its shared prompt prefix is run only once.
        verify_per_group: Descriptions per verify group, half violating (answer Yes) and half
            not (No) where the constraint allows.
        learning_rate: Peak AdamW learning rate (linear warm-up over the first 10% of the
            steps, then linear decay to zero).
        ranking_weight: Weight of the pairwise Yes-above-No ranking loss of verify groups,
            relative to the per-example cross-entropy.
        condense_weight: Weight of a condense (label question) example's loss relative to a
            verify example's.
        raw_share: Probability that a verify group's ``{human_constraints}`` is a raw
            constraint text (for ``--no-condense``) rather than a canonical condensed form.
        lora_rank: LoRA rank r.
        lora_alpha: LoRA scaling numerator (the update is scaled by alpha / r).
        lora_layers: How many of the top transformer layers get adapters (SmolLM2-135M has 30).
        seed: Seeds example sampling, LoRA initialisation and batch order; the same seed,
            data and config give the same weights.
        threads: torch CPU threads while training, or None to keep torch's setting.
    """

    steps: int = 60
    condense_per_step: int = 6
    verify_groups: int = 1
    verify_per_group: int = 8
    learning_rate: float = 3e-3
    ranking_weight: float = 1.0
    condense_weight: float = 1.0
    raw_share: float = 0.25
    lora_rank: int = 16
    lora_alpha: int = 32
    lora_layers: int = 10
    seed: int = 0
    threads: int | None = None


@dataclass(frozen=True)
class Example:
    """One training example: a prompt and the answer the model should give.

    Attributes:
        task: ``"condense"`` or ``"verify"``.
        prompt: The user prompt (before the chat template).
        answer: The target answer text.
    """

    task: str
    prompt: str
    answer: str


@dataclass(frozen=True)
class VerifyGroup:
    """One ``{human_constraints}`` text and the descriptions it is and is not violated by.

    Attributes:
        form: ``"condensed"`` (a canonical condensed form) or ``"raw"`` (a constraint's text).
        human_constraints: The text filled into the verify prompt.
        violating: Descriptions whose answer is Yes.
        allowed: Descriptions whose answer is No.
    """

    form: str
    human_constraints: str
    violating: tuple[str, ...]
    allowed: tuple[str, ...]

    def example(self, description: str) -> Example:
        """The verify example asking about ``description``."""
        answer = "Yes" if description in self.violating else "No"
        return Example("verify", verify_prompt(self.human_constraints, description), answer)


@dataclass
class AdaptResult:
    """What an adaptation produced.

    Attributes:
        path: The adapted model folder (``workspace.models/smollm2-135m-instruct-adapted``).
        model_id: Its model id, as :func:`~smallctl.models.llm.load_llm` reports it.
        losses: Training loss after each step.
        seconds: Wall-clock seconds per phase (``load``, ``train``, ``save``, ``total``).
        n_condense: Distinct label-question examples (one group per finetune constraint).
        n_verify: Distinct verify prompts the groups can ask.
        reused: True when an identical adaptation was already on disk and nothing was trained.
    """

    path: Path
    model_id: str
    losses: list[float]
    seconds: dict[str, float]
    n_condense: int
    n_verify: int
    reused: bool = False


@dataclass
class TrainingData:
    """The examples one adaptation samples from.

    Attributes:
        condense: Per finetune constraint, its label-question examples (one group).
        groups: Verify groups: one per distinct canonical form and one per raw constraint text.
    """

    condense: list[tuple[Example, ...]] = field(default_factory=list)
    groups: list[VerifyGroup] = field(default_factory=list)

    @property
    def n_verify(self) -> int:
        """How many distinct verify prompts the groups can ask."""
        return sum(len(g.violating) + len(g.allowed) for g in self.groups)

    def fingerprint(self) -> str:
        """A hash of every example, so new data never reuses old weights."""
        return stable_hash([[asdict(e) for e in group] for group in self.condense], [asdict(g) for g in self.groups])


def label_examples(record: ConstraintRecord) -> tuple[Example, ...]:
    """The label questions of ``record``'s text, answered from its labels."""
    answers = label_answers(record.forbids, record.collisions, record.env)
    return tuple(
        Example("condense", label_prompt(record.text, question, record.env), "Yes" if yes else "No")
        for (_, question), yes in zip(label_questions(record.env), answers)
    )


def build_training_data(records: Sequence[ConstraintRecord], descriptions: Mapping[str, Sequence[str]]) -> TrainingData:
    """Condense examples and verify groups from finetune-split ``records``.

    Every record gives a group of label-question examples and a raw verify group; every distinct canonical
    form gives a condensed verify group. Records of families missing from ``descriptions``
    give condense examples only.

    Raises:
        ValueError: if a record is not in the finetune split (train and test constraints must
            never be fitted).
    """
    data = TrainingData()
    condensed: dict[str, VerifyGroup] = {}
    for record in records:
        if record.split != "finetune":
            raise ValueError(f"constraint {record.id} is in the {record.split} split; only finetune constraints may be fitted")
        canonical = canonical_condensed(record.forbids, record.collisions, record.env)
        data.condense.append(label_examples(record))
        family = tuple(descriptions.get(record.env, ()))
        if not family:
            continue
        violating = tuple(d for d in family if violates(d, record, record.env))
        allowed = tuple(d for d in family if d not in set(violating))
        data.groups.append(VerifyGroup("raw", record.text, violating, allowed))
        condensed.setdefault(canonical, VerifyGroup("condensed", canonical, violating, allowed))
    data.groups.extend(condensed[k] for k in sorted(condensed))
    return data


def sample_steps(data: TrainingData, config: AdaptConfig) -> list[list[list[Example]]]:
    """The examples of each of ``config.steps`` steps, drawn deterministically with ``config.seed``.

    A step is a list of groups of examples sharing a prompt prefix: first
    ``condense_per_step`` label-question groups (one constraint each), then ``verify_groups`` verify groups, each a raw group with
    probability ``raw_share``, each asking about ``verify_per_group`` descriptions, half
    violating and half allowed (all allowed for a constraint nothing violates).
    """
    if not data.condense and not data.groups:
        raise ValueError("no training examples: give finetune constraints (and descriptions for verify)")
    rng = random.Random(config.seed)
    by_form = {form: [g for g in data.groups if g.form == form] for form in ("raw", "condensed")}
    condense_order: list[tuple[Example, ...]] = []
    steps = []
    for _ in range(config.steps):
        groups: list[list[Example]] = []
        for _ in range(config.condense_per_step if data.condense else 0):
            if not condense_order:
                condense_order = rng.sample(data.condense, len(data.condense))
            groups.append(list(condense_order.pop()))
        for _ in range(config.verify_groups if data.groups else 0):
            raw = bool(by_form["raw"]) and (not by_form["condensed"] or rng.random() < config.raw_share)
            group = rng.choice(by_form["raw" if raw else "condensed"])
            n_yes = min(config.verify_per_group // 2, len(group.violating)) if group.violating else 0
            chosen = rng.sample(group.violating, n_yes) + rng.sample(group.allowed, min(config.verify_per_group - n_yes, len(group.allowed)))
            groups.append([group.example(d) for d in chosen])
        steps.append(groups)
    return steps


# --------------------------------------------------------------------------- training


def _group_loss(causal_lm: Any, tokenizer: Any, chat_text: Callable[[str], str], examples: Sequence[Example], config: AdaptConfig) -> Any:
    """Summed loss of one group of examples sharing a prompt prefix, that prefix run once.

    Each example contributes the mean cross-entropy of its answer tokens followed by the
    end-of-turn token (so greedy decoding stops after the answer), times ``condense_weight``
    for a condense example. A group with both answers adds, per example, ``ranking_weight``
    times the mean pairwise logistic loss ``softplus(m_no - m_yes)`` over its (Yes, No) example
    pairs, where m is the Yes-minus-No logit: every example of a group shares most wording, so the plain loss is dominated by a shared Yes/No
    bias, and the pairwise term, blind to that bias, pushes only on what tells them apart.

    The common prefix runs as a batch of one; its key/value cache (gradients flow back
    through it) is repeated for the right-padded suffixes; logits are computed at answer
    positions only.
    """
    import torch

    from smallctl.models.llm.hf import answer_token_ids, cache_keyword, cache_of, common_prefix_length

    prompts = [tokenizer(chat_text(e.prompt), add_special_tokens=False)["input_ids"] for e in examples]
    answers = [tokenizer(e.answer, add_special_tokens=False)["input_ids"] + [tokenizer.eos_token_id] for e in examples]
    shared = common_prefix_length(prompts)
    decoder = causal_lm.model
    extra: dict[str, Any] = {}
    if shared:
        cache = cache_of(decoder(input_ids=torch.tensor([prompts[0][:shared]]), use_cache=True))
        cache.batch_repeat_interleave(len(examples))
        extra = {cache_keyword(decoder): cache, "use_cache": True}
    suffixes = [p[shared:] + a for p, a in zip(prompts, answers)]
    width = max(len(s) for s in suffixes)
    input_ids = torch.tensor([s + [tokenizer.pad_token_id] * (width - len(s)) for s in suffixes])
    mask = torch.tensor([[1] * (shared + len(s)) + [0] * (width - len(s)) for s in suffixes])
    positions = torch.arange(shared, shared + width).expand(len(suffixes), width)
    hidden = decoder(input_ids=input_ids, attention_mask=mask, position_ids=positions, **extra).last_hidden_state
    rows, columns, targets, weights = [], [], [], []
    for row, (prompt, answer, example) in enumerate(zip(prompts, answers, examples)):
        weight = config.condense_weight if example.task == "condense" else 1.0
        for k, token in enumerate(answer):
            rows.append(row)
            columns.append(len(prompt) - shared + k - 1)  # the logits at position p predict token p + 1
            targets.append(token)
            weights.append(weight / len(answer))
    logits = causal_lm.lm_head(hidden[torch.tensor(rows), torch.tensor(columns)]).float()
    token_loss = torch.nn.functional.cross_entropy(logits, torch.tensor(targets), reduction="none")
    loss = (token_loss * torch.tensor(weights)).sum()
    yes_rows = [i for i, e in enumerate(examples) if e.answer == "Yes"]
    no_rows = [i for i, e in enumerate(examples) if e.answer == "No"]
    if config.ranking_weight and yes_rows and no_rows:
        yes_ids, no_ids = answer_token_ids(tokenizer)
        first = torch.tensor([rows.index(i) for i in range(len(examples))])  # each example's first answer token
        answer_logits = logits[first]
        margin = torch.logsumexp(answer_logits[:, yes_ids], -1) - torch.logsumexp(answer_logits[:, no_ids], -1)
        pairs = torch.nn.functional.softplus(margin[no_rows][None, :] - margin[yes_rows][:, None])
        loss = loss + config.ranking_weight * pairs.mean() * (len(yes_rows) + len(no_rows))
    return loss


def _learning_rate(config: AdaptConfig, step: int) -> float:
    warmup = max(1, config.steps // 10)
    if step < warmup:
        return config.learning_rate * (step + 1) / warmup
    return config.learning_rate * max(0.0, (config.steps - step) / max(1, config.steps - warmup))


def _train(model: Any, tokenizer: Any, chat_text: Callable[[str], str], steps: list[list[list[Example]]], config: AdaptConfig, progress: Callable[[int, int, float], None] | None) -> tuple[Any, list[float]]:
    """Train LoRA adapters on ``model``'s top layers; return the merged bfloat16 model and the losses."""
    import torch
    from peft import LoraConfig, get_peft_model

    torch.manual_seed(config.seed)
    n_layers = model.config.num_hidden_layers
    lora = LoraConfig(
        r=config.lora_rank, lora_alpha=config.lora_alpha, lora_dropout=0.0, bias="none",
        target_modules=list(LORA_TARGETS), layers_to_transform=list(range(max(0, n_layers - config.lora_layers), n_layers)),
    )
    peft_model = get_peft_model(model, lora)
    causal_lm = peft_model.base_model.model
    parameters = [p for p in peft_model.parameters() if p.requires_grad]
    optimiser = torch.optim.AdamW(parameters, lr=config.learning_rate, weight_decay=0.0)
    losses = []
    peft_model.train()
    for step, groups in enumerate(steps):
        for group in optimiser.param_groups:
            group["lr"] = _learning_rate(config, step)
        n_examples = sum(len(g) for g in groups)
        total = 0.0
        for examples in groups:
            loss = _group_loss(causal_lm, tokenizer, chat_text, examples, config) / n_examples
            loss.backward()  # per group, so only one group's activations are held at a time
            total += loss.item()
        torch.nn.utils.clip_grad_norm_(parameters, 1.0)
        optimiser.step()
        optimiser.zero_grad(set_to_none=True)
        losses.append(total)
        if progress is not None:
            progress(step + 1, len(steps), total)
    merged = peft_model.merge_and_unload()
    return merged.to(torch.bfloat16).eval(), losses


def adapt_offline_decoder(
    records: Sequence[ConstraintRecord],
    descriptions: Mapping[str, Sequence[str]],
    *,
    config: AdaptConfig,
    workspace: Workspace,
    progress: Callable[[int, int, float], None] | None = None,
) -> AdaptResult:
    """Adapt the offline decoder on finetune-split ``records`` and save it into the workspace.

    Args:
        records: Finetune-split constraints (any other split raises ValueError).
        descriptions: Per env family, its description vocabulary (e.g. ``{"grid": DESCRIPTIONS}``).
        config: Steps, examples per step, learning rate, loss weights, LoRA shape, seed.
        workspace: The adapted model goes to ``workspace.models/smollm2-135m-instruct-adapted``.
        progress: Called after each step with (step, steps, loss).

    Returns:
        The folder, model id, per-step losses and timings. If the folder already holds an
        adaptation of the same base weights with the same config and data, it is reused.
    """
    import torch

    started = time.perf_counter()
    data = build_training_data(records, descriptions)
    base_id = model_id_for(base_folder(workspace.ensure()))
    fingerprint = stable_hash(base_id, PROMPT_VERSION, asdict(config), data.fingerprint())
    destination = workspace.models / ADAPTED_NAME
    manifest = read_manifest(destination)
    n_verify = data.n_verify
    if manifest is not None and manifest.get("adaptation") == fingerprint:
        return AdaptResult(
            destination, model_id_for(destination), list(manifest["losses"]), {"total": time.perf_counter() - started},
            sum(len(g) for g in data.condense), n_verify, reused=True,
        )
    base = load_offline(workspace, adapt=False)
    loaded = time.perf_counter()
    previous_threads = torch.get_num_threads()
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    try:
        model, losses = _train(base.model, base.tokenizer, base.chat_text, sample_steps(data, config), config, progress)
    finally:
        torch.set_num_threads(previous_threads)
    trained = time.perf_counter()
    with atomic_directory(destination) as folder:
        model.save_pretrained(folder)
        base.tokenizer.save_pretrained(folder)
        write_manifest(folder, {
            "name": ADAPTED_NAME, "base": base_id, "adaptation": fingerprint, "prompt_version": PROMPT_VERSION,
            "config": asdict(config), "losses": losses, "constraint_ids": sorted(r.id for r in records),
        })
    done = time.perf_counter()
    seconds = {"load": loaded - started, "train": trained - loaded, "save": done - trained, "total": done - started}
    return AdaptResult(destination, model_id_for(destination), losses, seconds, sum(len(g) for g in data.condense), n_verify)
