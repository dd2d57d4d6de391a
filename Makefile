# spraytaichi: `make demo` runs the default scene, `make test` the whole test suite, `make bench`
# the kernel speed tests. Each target first runs .ci/bootstrap (system libraries, .venv, package).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: bootstrap demo test test-fast bench clean

bootstrap:
	PYTHON=$(PYTHON) VENV=$(VENV) ./.ci/bootstrap

demo: bootstrap
	$(BIN)/spraytaichi run scenes/demo.yaml --out results/demo

test: bootstrap
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

test-fast: bootstrap
	$(BIN)/python -m pytest -q -m "not slow"

bench: bootstrap
	$(BIN)/python kernels/run_all.py --json results/bench.json

clean:
	rm -rf results .pytest_cache
