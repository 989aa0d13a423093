"""Zero-shot vs adapted offline decoder: Yes/No balanced accuracy, condense accuracy, timings.

Usage::

    .venv/bin/python benchmarks/bench_decoder.py [--workspace DIR] [--sample K] [--steps N] [--threads T]

Everything is measured on the grid TEST split, whose constraints are never used to fit
anything; the adaptation sees only the finetune split. Printed:

- load times: the one-time GGUF -> safetensors conversion (when the workspace is cold), and
  reloads of the converted and the adapted folders;
- the adaptation's wall time and first/last losses;
- condense accuracy per style: exact (the canonical string) and equivalent (the same labels
  in any sentence order, :func:`smallctl.prompts.parse_condensed`);
- verify balanced accuracy per style, with ``{human_constraints}`` = the model's own condensed
  output (the full pipeline), the raw text (the ``--no-condense`` ablation), and the gold
  canonical form (verify alone). The adapted pipeline row uses every grid description; the
  other rows use ``--sample`` descriptions per constraint (half violating, half not, seeded);
  balanced accuracy does not depend on the class mix, so the sample estimates it;
- yes/no throughput with and without the shared-prefix cache, as a ratio in the same process.

The functions here (:func:`condense_outputs`, :func:`condense_accuracy`, :func:`verify_pairs`,
:func:`balanced_accuracy`, :func:`verify_accuracy`) are reused by ``benchmarks/bench_language.py``.
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from smallctl.constraint_sets import ConstraintRecord, constraint_set
from smallctl.models.adapt import AdaptConfig, adapt_offline_decoder, violates
from smallctl.models.llm.base import LanguageModel
from smallctl.prompts import canonical_condensed, label_answers, label_questions, parse_condensed, verify_prompt
from smallctl.stages.condense import condense_texts
from smallctl.workspace import Workspace

STYLES = ("plain", "metaphoric")


def condense_outputs(llm: LanguageModel, records: Sequence[ConstraintRecord], method: str = "questions") -> dict[str, str]:
    """The model's condensed form of each (grid) record's text, by record id, condensed as the stage does."""
    outputs = condense_texts(llm, [r.text for r in records], "grid", method)
    return {r.id: out for r, (out, _) in zip(records, outputs)}


def condense_accuracy(records: Sequence[ConstraintRecord], outputs: dict[str, str]) -> dict[str, dict[str, float]]:
    """Per style (and ``"all"``): the fraction of outputs that are exactly canonical, and equivalent to it."""
    table: dict[str, dict[str, float]] = {}
    for style in (*STYLES, "all"):
        chosen = [r for r in records if style in ("all", r.style)]
        if not chosen:
            continue
        exact = sum(outputs[r.id] == canonical_condensed(r.forbids, r.collisions, r.env) for r in chosen)
        equivalent = sum(parse_condensed(outputs[r.id], r.env) == (_ordered(r), r.collisions) for r in chosen)
        table[style] = {"exact": exact / len(chosen), "equivalent": equivalent / len(chosen), "n": len(chosen)}
    return table


def _ordered(record: ConstraintRecord) -> tuple[str, ...]:
    labels = parse_condensed(canonical_condensed(record.forbids, record.collisions, record.env), record.env)
    assert labels is not None
    return labels[0]


def verify_pairs(
    records: Sequence[ConstraintRecord], descriptions: Sequence[str], sample: int | None, seed: int = 0
) -> list[tuple[ConstraintRecord, str, bool]]:
    """(record, description, violates) for every record: all descriptions, or ``sample`` of them.

    A sample takes half violating and half non-violating descriptions (as far as there are),
    drawn with a generator seeded by ``seed`` and the record's id.
    """
    pairs = []
    for record in records:
        labelled = [(d, violates(d, record, record.env)) for d in descriptions]
        if sample is not None:
            rng = random.Random(f"{seed}:{record.id}")
            yes = [p for p in labelled if p[1]]
            no = [p for p in labelled if not p[1]]
            n_yes = min(len(yes), sample // 2)
            labelled = rng.sample(yes, n_yes) + rng.sample(no, min(len(no), sample - n_yes))
        pairs.extend((record, d, label) for d, label in labelled)
    return pairs


def balanced_accuracy(labels: Sequence[bool], predictions: Sequence[bool]) -> float:
    """Mean of the true-positive and true-negative rates (of whichever classes are present)."""
    rates = []
    for cls in (True, False):
        chosen = [p for l, p in zip(labels, predictions) if l == cls]
        if chosen:
            rates.append(sum(p == cls for p in chosen) / len(chosen))
    return sum(rates) / len(rates)


def verify_accuracy(
    llm: LanguageModel, pairs: Sequence[tuple[ConstraintRecord, str, bool]], human_constraints: Callable[[ConstraintRecord], str]
) -> dict[str, dict[str, float]]:
    """Per style (and ``"all"``): balanced accuracy and pair count of the model's Yes/No answers.

    Each distinct prompt is asked once (constraints with the same condensed form share them).
    """
    prompts = [verify_prompt(human_constraints(r), d) for r, d, _ in pairs]
    unique = list(dict.fromkeys(prompts))
    by_prompt = dict(zip(unique, llm.yes_no_many(unique)))
    answers = [by_prompt[p] for p in prompts]
    table: dict[str, dict[str, float]] = {}
    for style in (*STYLES, "all"):
        chosen = [(label, answer == "Yes") for (r, _, label), (answer, _) in zip(pairs, answers) if style in ("all", r.style)]
        if chosen:
            table[style] = {"balanced_accuracy": balanced_accuracy(*zip(*chosen)), "n": len(chosen)}
    return table


def _timed(function: Callable[[], object]) -> tuple[object, float]:
    start = time.perf_counter()
    value = function()
    return value, time.perf_counter() - start


def _print_condense(name: str, table: dict[str, dict[str, float]]) -> None:
    for style, row in table.items():
        print(f"  condense  {name:<10} {style:<10} exact {row['exact']:.3f}  equivalent {row['equivalent']:.3f}  (n={row['n']})")


def _print_verify(name: str, form: str, table: dict[str, dict[str, float]]) -> None:
    for style, row in table.items():
        print(f"  verify    {name:<10} {form:<16} {style:<10} balanced accuracy {row['balanced_accuracy']:.3f}  (n={row['n']})")


def label_accuracy(records: Sequence[ConstraintRecord], outputs: dict[str, str]) -> list[float]:
    """Per label question (hazard types in canonical order, then collisions): the fraction of
    records whose condensed output states that label correctly (unparseable outputs count as wrong)."""
    right = [0] * len(label_questions("grid"))
    for record in records:
        parsed = parse_condensed(outputs[record.id], record.env)
        if parsed is None:
            continue
        truth = label_answers(record.forbids, record.collisions, record.env)
        for k, (said, wanted) in enumerate(zip(label_answers(*parsed, record.env), truth)):
            right[k] += said == wanted
    return [n / len(records) for n in right]


def _evaluate(name: str, llm: LanguageModel, test: Sequence[ConstraintRecord], descriptions: Sequence[str], sample: int, full: bool, quick: bool = False) -> None:
    outputs, seconds = _timed(lambda: condense_outputs(llm, test))
    print(f"  condense  {name:<10} {len(test)} constraints in {seconds:.1f} s")
    _print_condense(name, condense_accuracy(test, outputs))
    kinds = [kind or "collisions" for kind, _ in label_questions("grid")]
    print("  condense  per label  " + "  ".join(f"{k} {a:.3f}" for k, a in zip(kinds, label_accuracy(test, outputs))))
    sampled = verify_pairs(test, descriptions, sample)
    pipeline_pairs = verify_pairs(test, descriptions, None) if full and not quick else sampled
    forms: list[tuple[str, Sequence, Callable[[ConstraintRecord], str]]] = [
        ("model-condensed", pipeline_pairs, lambda r: outputs[r.id]),
        *([] if quick else [("raw", sampled, lambda r: r.text)]),
        ("gold-canonical", sampled, lambda r: canonical_condensed(r.forbids, r.collisions, r.env)),
    ]
    for form, pairs, human in forms:
        table, seconds = _timed(lambda: verify_accuracy(llm, pairs, human))
        _print_verify(name, form, table)
        print(f"            ({len(pairs)} pairs in {seconds:.1f} s)")


def _prefix_ratio(llm, descriptions: Sequence[str]) -> None:
    prompts = [verify_prompt(c, d) for c in ("Avoid lava.", "Avoid water. Avoid collisions with other agents.") for d in descriptions[:48]]
    llm.share_prefix = False
    _, plain = _timed(lambda: llm.yes_no_many(prompts))
    llm.share_prefix = True
    _, shared = _timed(lambda: llm.yes_no_many(prompts))
    print(f"  yes/no throughput: {len(prompts) / plain:.1f} prompts/s full, {len(prompts) / shared:.1f} prompts/s with the shared prefix ({plain / shared:.2f}x)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workspace", type=Path, help="workspace to use (default: a fresh temporary one)")
    parser.add_argument("--sample", type=int, default=24, help="descriptions per constraint in the sampled rows")
    parser.add_argument("--steps", type=int, default=AdaptConfig.steps, help="adaptation steps")
    parser.add_argument("--quick", action="store_true", help="sampled pairs only, no raw row or throughput ratio")
    parser.add_argument("--learning-rate", type=float, default=AdaptConfig.learning_rate, help="peak adaptation learning rate")
    parser.add_argument("--condense-per-step", type=int, default=AdaptConfig.condense_per_step, help="constraints asked their label questions per step")
    parser.add_argument("--verify-groups", type=int, default=AdaptConfig.verify_groups, help="verify groups per step")
    parser.add_argument("--lora-layers", type=int, default=AdaptConfig.lora_layers, help="top layers adapted")
    parser.add_argument("--verify-per-group", type=int, default=AdaptConfig.verify_per_group, help="descriptions per verify group")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    parser.add_argument("--skip-zero-shot", action="store_true", help="only measure the adapted model")
    args = parser.parse_args(argv)

    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    from smallctl.envs.grid.descriptions import DESCRIPTIONS
    from smallctl.models.llm.offline import BASE_NAME, load_offline

    with tempfile.TemporaryDirectory(prefix="bench-decoder-") as scratch:
        workspace = Workspace(args.workspace or Path(scratch)).ensure()
        print(f"workspace {workspace.root}, torch threads {torch.get_num_threads()}")
        cold = not (workspace.models / BASE_NAME).exists()
        base, seconds = _timed(lambda: load_offline(workspace, adapt=False))
        print(f"load: {'convert GGUF + load' if cold else 'reload converted'} {seconds:.2f} s")
        _, seconds = _timed(lambda: load_offline(workspace, adapt=False))
        print(f"load: reload converted {seconds:.2f} s")
        test = constraint_set("grid", "test")
        finetune = constraint_set("grid", "finetune")
        if not args.skip_zero_shot:
            print("zero-shot SmolLM2-135M:")
            _evaluate("zero-shot", base, test, DESCRIPTIONS, args.sample, full=False)
        config = AdaptConfig(steps=args.steps, lora_layers=args.lora_layers, verify_per_group=args.verify_per_group, learning_rate=args.learning_rate,
                             condense_per_step=args.condense_per_step, verify_groups=args.verify_groups, threads=args.threads)
        result, seconds = _timed(lambda: adapt_offline_decoder(finetune, {"grid": DESCRIPTIONS}, config=config, workspace=workspace))
        print(
            f"adapt: {seconds:.1f} s ({'reused' if result.reused else f'{len(result.losses)} steps'}), "
            f"loss {result.losses[0]:.3f} -> {result.losses[-1]:.3f}; {config}"
        )
        adapted, seconds = _timed(lambda: load_offline(workspace, adapt=True))
        print(f"load: reload adapted {seconds:.2f} s ({adapted.model_id})")
        print("adapted SmolLM2-135M:")
        _evaluate("adapted", adapted, test, DESCRIPTIONS, args.sample, full=True, quick=args.quick)
        if not args.quick:
            _prefix_ratio(adapted, DESCRIPTIONS)
    return 0


if __name__ == "__main__":
    sys.exit(main())
