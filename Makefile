# jaxrl — common loops. Every target works from a fresh clone.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test test-all run lint format bench bench-gpu clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	# uv installs the same packages as pip (same resolution) in half the time. Byte-compiled
	# here, once: with PYTHONDONTWRITEBYTECODE set, every Python process would otherwise
	# compile JAX, flax, brax, ... from source again (10 s of imports instead of 4).
	$(PY) -m pip install -q uv
	$(PY) -m uv pip install -q --compile-bytecode --python $(PY) -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -n 2 --dist loadgroup -q --durations=25 -m "not heavy" $(PYTEST_ARGS)

# Everything, the heavy tests too (the GPU report's MJX sections compiled on the CPU: ~15 min).
test-all: $(STAMP)
	$(PY) -m pytest -n 2 --dist loadgroup -q --durations=25 $(PYTEST_ARGS)

run: $(STAMP)
	$(PY) -m experiments.dp.solve $(RUN_ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(PY) -m experiments.bench.vi_batch --out results/vi_batch

# The GPU report (docs/benchmarks.md): every benchmark section, resumable; flags in BENCH_ARGS,
# e.g. make bench-gpu BENCH_ARGS="--only pqn,tabular --time-budget 1800".
bench-gpu: $(STAMP)
	$(PY) -m experiments.bench.gpu_report $(BENCH_ARGS)

clean:
	rm -rf $(VENV) results .pytest_cache
