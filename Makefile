# Two entry points: `make run` and `make test`. Both create .venv when missing and install into it.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint bench clean

$(BIN)/python:
	@command -v $(PY) >/dev/null 2>&1 || { echo "need $(PY) on PATH (or make PY=python3)"; exit 1; }
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# torch first, pinned to the CPU wheel: the project's own requirement is a range that it satisfies.
$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

# the default swarm: four APRIL robots, three teachers of different competence, the maze with the
# descriptor under which APRIL gets out of it (README, docs/benchmarks.md)
RUN_ARGS ?= maze --robots 4 --teachers expert,competent,novice --queries 12 \
	--descriptor occupancy --occupancy-smooth 2 --set horizon=600 --learner-params C=100,sigma0=0.3

run: $(STAMP)
	$(BIN)/swarm run $(RUN_ARGS)

test: $(STAMP)
	$(BIN)/python -m pytest -q

# style and types; CI runs it after the tests (.ci/run)
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python tools/bench_sim.py

clean:
	rm -rf $(VENV) .pytest_cache
