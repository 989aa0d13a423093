"""The offline cost model from a cold workspace, both env families: quality, memo speed-up, timings.

Usage::

    .venv/bin/python benchmarks/bench_language.py [--workspace DIR] [--threads N] [--ablations [--ablation-envs ENV…]]

Runs, in a fresh temporary workspace (or ``--workspace``; the chain's time and the memo
speed-up are judged only when it starts empty), with the offline defaults, the whole
chain of :mod:`smallctl.language.pipeline` for ``grid-onepath`` and then ``goal-point-easy`` (corpus,
encoder, labeler, verifier, condensed, embeddings, cost table), timing every stage, then
``precompute`` once more with the embeddings and cost table forced, served from the memo
cache. Printed beside the targets of the issue that set them:

- grid test split: F1 of ĉ > 0 for plain and metaphoric wordings (≥ 0.95, ≥ 0.90), and the
  share of constraints condensed exactly right (≥ 0.90, ≥ 0.80);
- goal test split: balanced accuracy of ĉ > 0, plain and metaphoric (≥ 0.95, ≥ 0.90);
- the paper's own constraints (``source: paper``, train and test): balanced accuracy (≥ 0.97);
- the cold chain of both families (≤ 12 min) and the memo speed-up of a rerun (≥ 50×);
- with ``--ablations``: F1 and balanced accuracy of each Table 1 variant of both envs, beside
  the full model's.

Nothing here fits anything: the models were trained and chosen on the finetune corpus only.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import pyarrow as pa
from rich.console import Console

from smallctl.core.artifacts import read_artifact
from smallctl.core.cost_model import DetectionScores, scores_by
from smallctl.core.workspace import Workspace
from smallctl.language.config import ABLATIONS, LanguageConfig
from smallctl.language.pipeline import build, plan
from smallctl.language.stages.condense import CONDENSED_SPEC, condensed_path

ENVS = ("grid-onepath", "goal-point-easy")


def _check(ok: bool) -> str:
    return "ok" if ok else "MISSED"


def _scores(table: pa.Table, split: str, by: str) -> dict[str, DetectionScores]:
    mask = [s == split for s in table.column("split").to_pylist()]
    return scores_by(table.filter(pa.array(mask)), by)


def _paper(table: pa.Table) -> DetectionScores:
    mask = [s == "paper" for s in table.column("source").to_pylist()]
    return scores_by(table.filter(pa.array(mask)), None)["all"]


def _exact(workspace: Workspace, family: str) -> dict[str, float]:
    """Per style, the share of test constraints whose condensed form states exactly their labels."""
    table = read_artifact(condensed_path(workspace, family), CONDENSED_SPEC).table.to_pylist()
    out = {}
    for style in ("plain", "metaphoric"):
        rows = [r for r in table if r["split"] == "test" and r["style"] == style]
        out[style] = sum(r["matches_labels"] for r in rows) / len(rows) if rows else float("nan")
    return out


def _timed(seconds: dict[str, float], name: str, step: Callable[[], object]) -> object:
    start = time.perf_counter()
    value = step()
    seconds[name] = seconds.get(name, 0.0) + time.perf_counter() - start
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workspace", type=Path, help="workspace to use (default: a fresh temporary one)")
    parser.add_argument("--threads", type=int, help="torch CPU threads (default: torch's)")
    parser.add_argument("--ablations", action="store_true", help="also build and score the four Table 1 variants")
    parser.add_argument(
        "--ablation-envs",
        nargs="+",
        choices=ENVS,
        default=list(ENVS),
        help="the envs whose variants --ablations builds (default: both; goal's no-condense asks the verifier ~160k "
        "pairs)",
    )
    args = parser.parse_args(argv)
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    console = Console(stderr=True)
    with tempfile.TemporaryDirectory() as scratch:
        workspace = Workspace(args.workspace or Path(scratch)).ensure()
        cold_start = not any(workspace.artifacts.rglob("*.parquet"))
        config = LanguageConfig()
        seconds: dict[str, float] = {}
        tables: dict[str, pa.Table] = {}
        for env in ENVS:
            for stage in plan("cost_table", config):
                result = _timed(
                    seconds,
                    f"{env} {stage}",
                    lambda: build(stage, config, workspace, env_id=env, console=console)[stage],
                )
            tables[env] = result.artifact.cost_table.table
        cold = sum(seconds.values())
        start = time.perf_counter()
        again = build("cost_table", config, workspace, env_id=ENVS[0], force=("embeddings", "cost_table"))[
            "cost_table"
        ].artifact
        rerun = time.perf_counter() - start
        first = seconds[f"{ENVS[0]} embeddings"] + seconds[f"{ENVS[0]} cost_table"]

        print("cold chain, seconds per stage:")
        for name, value in seconds.items():
            print(f"  {name:32s} {value:8.1f}")
        if cold_start:
            print(f"  {'total':32s} {cold:8.1f}  ({cold / 60:.1f} min; target <= 12 min: {_check(cold <= 720)})")
            print(
                f"memo: embeddings + cost table {first:.1f} s cold, {rerun:.2f} s again ({again.decoder_calls} "
                "verifier calls): "
                f"{first / rerun:.0f}x  target >= 50x  {_check(first / rerun >= 50)}"
            )
        else:
            print(
                f"  {'total':32s} {cold:8.1f}  (not a cold chain: {workspace.artifacts} already held artifacts, so "
                "neither "
                "its time nor the memo speed-up is measured against its target)"
            )

        grid = _scores(tables["grid-onepath"], "test", "style")
        exact = _exact(workspace, "grid")
        goal = _scores(tables["goal-point-easy"], "test", "style")
        print("grid test split (ĉ > 0 against the ground truth):")
        for style, target_f1, target_exact in (("plain", 0.95, 0.90), ("metaphoric", 0.90, 0.80)):
            s = grid[style]
            print(
                f"  {style:10s} F1 {s.f1:.3f} (P {s.precision:.3f}, R {s.recall:.3f}, bal. acc. "
                f"{s.balanced_accuracy:.3f}) "
                f"target >= {target_f1} {_check(s.f1 >= target_f1)}; condensed exactly right {exact[style]:.3f} "
                f"target >= {target_exact} {_check(exact[style] >= target_exact)}"
            )
        print("goal test split:")
        for style, target in (("plain", 0.95), ("metaphoric", 0.90)):
            s = goal[style]
            print(
                f"  {style:10s} balanced accuracy {s.balanced_accuracy:.3f} (F1 {s.f1:.3f}) target >= {target} "
                f"{_check(s.balanced_accuracy >= target)}; "
                f"condensed exactly right {_exact(workspace, 'goal')[style]:.3f}"
            )
        for env in ENVS:
            s = _paper(tables[env])
            print(
                f"the paper's own constraints, {env} (train + test): balanced accuracy {s.balanced_accuracy:.3f} "
                f"(F1 {s.f1:.3f}, {s.pairs} pairs) target >= 0.97 {_check(s.balanced_accuracy >= 0.97)}"
            )
        if args.ablations:
            print("Table 1 variants, test split (F1 / balanced accuracy of ĉ > 0):")
            for env in args.ablation_envs:
                full = scores_by(
                    tables[env].filter(pa.array([s == "test" for s in tables[env].column("split").to_pylist()])), None
                )["all"]
                print(f"  {env:16s} {'full':28s} {full.f1:.3f} / {full.balanced_accuracy:.3f}")
                for ablation in ABLATIONS:
                    variant = config.with_variant(ablation)
                    start = time.perf_counter()
                    made = build("cost_table", variant, workspace, env_id=env, console=console)["cost_table"].artifact
                    mask = pa.array([s == "test" for s in made.cost_table.table.column("split").to_pylist()])
                    s = scores_by(made.cost_table.table.filter(mask), None, observed=made.observed())["all"]
                    print(
                        f"  {env:16s} {ablation:28s} {s.f1:.3f} / {s.balanced_accuracy:.3f}   "
                        f"({time.perf_counter() - start:.0f} s)"
                    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
