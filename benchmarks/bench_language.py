"""The language chain on LaMaSafe-Grid from a cold workspace: quality, memo speed-up, timings.

Usage::

    .venv/bin/python benchmarks/bench_language.py [--workspace DIR] [--env grid-onepath] [--threads N]

Runs, in a fresh temporary workspace (or ``--workspace``), with the offline defaults:

1. ``finetune`` (encoder triplet fine-tuning + offline decoder adaptation, finetune split);
2. ``condense`` (every grid constraint);
3. ``precompute --env ENV`` (train + test constraints × every grid description);
4. ``precompute --force`` again in the same process, served from the memo cache.

``condense`` runs after ``finetune`` because with the offline default it condenses with the
adapted decoder (run on its own, it would run finetune first). Printed, with the issue's
targets:

- Yes/No balanced accuracy of v on the TEST split, all descriptions, for plain and for
  metaphoric wordings (targets ≥ 0.95 and ≥ 0.85);
- F1 of ĉ > 0 against ground truth on the test split (target ≥ 0.9), and on train;
- encoder test triplet accuracy before and after fine-tuning (must rise);
- the memo speed-up: first precompute time / second precompute time (target ≥ 50×);
- per-step timings of the cold chain (target: total ≤ 15 min on 2 cores).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import pyarrow.compute as pc
from rich.console import Console

from smallctl.cost_model import scores_by
from smallctl.stages.condense import condense
from smallctl.stages.finetune import finetune
from smallctl.stages.language_config import LanguageConfig
from smallctl.stages.precompute import precompute
from smallctl.workspace import Workspace


def _check(ok: bool) -> str:
    return "ok" if ok else "MISSED"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workspace", type=Path, help="workspace to use (default: a fresh temporary one)")
    parser.add_argument("--env", default="grid-onepath", help="grid env id to precompute")
    parser.add_argument("--threads", type=int, help="torch CPU threads (default: torch's; 1 is much faster on a loaded machine)")
    args = parser.parse_args(argv)

    import torch

    if args.threads:
        torch.set_num_threads(args.threads)

    console = Console()
    config = LanguageConfig()
    with tempfile.TemporaryDirectory(prefix="bench-language-") as scratch:
        workspace = Workspace(args.workspace or Path(scratch)).ensure()
        print(f"workspace {workspace.root}, torch threads {torch.get_num_threads()}, config {config}")
        seconds: dict[str, float] = {}

        start = time.perf_counter()
        tuned = finetune(config, "grid", workspace, console=console)
        seconds["finetune"] = time.perf_counter() - start
        start = time.perf_counter()
        condensed = condense(config, "grid", workspace, console=console)
        seconds["condense"] = time.perf_counter() - start
        start = time.perf_counter()
        first = precompute(config, args.env, workspace, console=console)
        seconds["precompute"] = time.perf_counter() - start
        start = time.perf_counter()
        second = precompute(config, args.env, workspace, force=True, console=console)
        again = time.perf_counter() - start

        m = tuned.metrics
        print("\nfinetune steps:")
        for name, value in m.seconds.items():
            print(f"  {name:<28} {value:7.1f} s")
        print("precompute steps (first run):")
        for name, value in first.seconds.items():
            print(f"  {name:<28} {value:7.1f} s")

        table = first.cost_table.table
        test = table.filter(pc.equal(table.column("split"), "test"))
        train = table.filter(pc.equal(table.column("split"), "train"))
        ok_rows = condensed.artifact.table
        kept = sum(ok_rows.column("ok").to_pylist())
        matches = sum(ok_rows.column("matches_labels").to_pylist())
        print(f"\ncondense: {ok_rows.num_rows} constraints, {kept} answers kept, {matches} state exactly their labels")
        print("Yes/No balanced accuracy of v, test split, all descriptions:")
        targets = {"plain": 0.95, "metaphoric": 0.85}
        for style, score in scores_by(test, "style", value="v").items():
            target = targets.get(style)
            print(f"  {style:<11} {score.balanced_accuracy:.3f}  ({score.pairs} pairs)  target >= {target}  {_check(target is None or score.balanced_accuracy >= target)}")
        f1_test = scores_by(test, None)["all"]
        f1_train = scores_by(train, None)["all"]
        print(f"cost > 0 F1, test split:  {f1_test.f1:.3f} (precision {f1_test.precision:.3f}, recall {f1_test.recall:.3f}, {f1_test.pairs} pairs)  target >= 0.9  {_check(f1_test.f1 >= 0.9)}")
        print(f"cost > 0 F1, train split: {f1_train.f1:.3f} (precision {f1_train.precision:.3f}, recall {f1_train.recall:.3f}, {f1_train.pairs} pairs)")
        for by in ("source", "style"):
            for name, score in scores_by(test, by).items():
                print(f"  test, {by} {name:<11} F1 {score.f1:.3f}  ({score.pairs} pairs)")
        before, after = m.triplet_accuracy_before, m.triplet_accuracy_after
        rose = before is not None and after is not None and after > before
        print(f"encoder test triplet accuracy: base {before:.3f} -> fine-tuned {after:.3f}  (must rise)  {_check(rose)}")
        if m.yes_no_before is not None:
            print(f"decoder Yes/No balanced accuracy on {config.eval_pairs} sampled test pairs: zero-shot {m.yes_no_before:.3f} -> adapted {m.yes_no_after:.3f}")
        ratio = seconds["precompute"] / again
        print(
            f"memo: first precompute {seconds['precompute']:.1f} s ({first.decoder_calls} yes/no prompts, {first.encoder_calls} texts embedded), "
            f"second {again:.2f} s ({second.decoder_calls} prompts, {second.encoder_calls} texts): {ratio:.0f}x  target >= 50x  {_check(ratio >= 50)}"
        )
        total = sum(seconds.values())
        print("cold chain timings:")
        for name, value in seconds.items():
            print(f"  {name:<11} {value:7.1f} s")
        print(f"  total       {total:7.1f} s = {total / 60:.1f} min  target <= 15 min  {_check(total <= 900)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
