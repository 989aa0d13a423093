# The README's two commands are `make demo` and `make test`; each builds .venv first if needed.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
SMALLCTL := $(BIN)/smallctl
REPRO := grid goal agents4 oracle ablation learners
# uv installs the locked set (uv.lock) and checks the lock against pyproject.toml. It lives in
# its own small venv, pinned here, so that `uv sync` never removes itself from .venv.
UV_VERSION := 0.13.15
UV := .uv/bin/uv

.PHONY: venv demo test format layers bench lock lock-check clean-venv results-table $(addprefix repro-,$(REPRO))

$(UV):
	$(PYTHON) -m venv .uv
	.uv/bin/pip install --quiet uv==$(UV_VERSION)

# .venv holds exactly the locked set: the project (editable) with its dev extra, nothing newer
# and nothing else. Every target syncs it first (a no-op taking milliseconds when it is up to
# date), so a changed lock or a drifted venv is put right. `--locked` refuses a lock that no
# longer matches pyproject.toml instead of re-resolving it.
# After a change of the lock the installed packages are compiled to bytecode once (stamp
# .venv/.compiled): uv does not compile by default, and where PYTHONDONTWRITEBYTECODE is set
# every process would otherwise recompile torch, transformers and sentence-transformers on
# import (measured here: 41 s of a 84 s precompute rerun under load).
venv: | $(UV)
	@$(UV) sync --locked --extra dev --python $(PYTHON) --quiet
	@if [ ! $(VENV)/.compiled -nt uv.lock ]; then \
	  $(UV) sync --locked --extra dev --python $(PYTHON) --quiet --compile-bytecode && touch $(VENV)/.compiled; fi

# Refresh the lock on purpose, after changing a dependency in pyproject.toml; then commit both
# and check the result with `../shared/tools/fresh-clone-check test`.
lock: | $(UV)
	$(UV) lock

# One line and a non-zero exit when pyproject.toml and uv.lock disagree (run by CI first).
# Any other failure of the check (say, no index reachable) is shown as uv printed it.
lock-check: | $(UV)
	@out=$$($(UV) lock --check 2>&1) || { \
	  case "$$out" in *"needs to be updated"*) \
	    echo "uv.lock is stale: pyproject.toml changed without re-locking; run 'make lock' and commit uv.lock" >&2;; \
	  *) echo "$$out" >&2;; esac; exit 1; }

# The main job: the whole pipeline on grid-onepath with the offline models (condense, finetune,
# precompute, train mappo and small-mappo, evaluate both, one comparison table and two GIFs).
demo: venv
	$(SMALLCTL) demo

# The tests, after two static checks: the layers contract of pyproject.toml (import-linter) and
# ruff's lint and format check (`make format` rewrites the tree in ruff's format).
test: lock-check venv
	$(BIN)/lint-imports --no-cache
	$(BIN)/ruff check --quiet .
	$(BIN)/ruff format --check --quiet .
	$(BIN)/python -m pytest -q

# Which top-level part of smallctl imports which (tools/layer_graph.py, from import-linter's graph).
layers: venv
	$(BIN)/python tools/layer_graph.py

format: venv
	$(BIN)/ruff check --fix --quiet .
	$(BIN)/ruff format --quiet .

bench: venv
	$(BIN)/python benchmarks/bench_grid.py

clean-venv:
	rm -rf $(VENV) .uv

# The README's results table, rewritten from docs/results/*/report.md (after a repro-* target).
results-table: venv
	$(BIN)/python -m smallctl.lab.report.readme_table README.md docs/results

# Reproductions of the paper's figures and table (issue 6): `make repro-<name>` runs the sweep
# experiments/<name>.toml and writes its report (report.md and figures) to docs/results/<name>.
#   QUICK=1          the quick budget (what docs/results/ holds); without it the paper-scale
#                    full budget, reported to docs/results/<name>-full. The expected time of
#                    each budget is in the header of its experiments/<name>.toml.
#   WORKERS=N        runs at once (default 2).
#   RAY=--ray        run on a local Ray instance; RAY='--ray-address HOST:PORT' on a cluster.
#   WORKSPACE=DIR    the smallctl workspace (default smallctl-workspace); re-running skips
#                    complete runs and resumes interrupted ones.
# The report is written even when some runs fail (it lists them); the target then exits with
# the sweep's status, so a partial reproduction still fails the make.
BUDGET = $(if $(QUICK),quick,full)
WORKERS ?= 2
WORKSPACE ?= smallctl-workspace
RESULTS = docs/results/$*$(if $(QUICK),,-full)

$(addprefix repro-,$(REPRO)): repro-%: venv
	$(SMALLCTL) --workspace $(WORKSPACE) sweep experiments/$*.toml --budget $(BUDGET) --workers $(WORKERS) $(RAY); \
	status=$$?; \
	$(SMALLCTL) --workspace $(WORKSPACE) report $(WORKSPACE)/sweeps/$*-$(BUDGET) --out $(RESULTS) || exit $$?; \
	exit $$status
