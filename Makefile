# The only commands a newcomer needs: `make demo` and `make test` (CI runs the same).
SHELL := /bin/bash
PY := .venv/bin/python
# The product's own dependencies (what `make demo` needs), then the development tools on top.
RUNTIME_STAMP := .venv/.runtime-stamp
STAMP := .venv/.installed-stamp
FRONT_SRC := $(shell find frontend/src frontend/index.html frontend/package.json frontend/vite.config.* frontend/tsconfig*.json -type f 2>/dev/null)
BACKEND_SRC := $(shell find backend -name '*.py' 2>/dev/null)
PY_PATHS := backend worker tests migrations
# pytest-xdist workers for `make test`: the suite is sized for this project's 2-core machine
PYTEST_WORKERS ?= 2
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: demo test lint typecheck pytest frontend venv runtime chromium serve worker clean

## demo: install, build, prepare the demo store (cached) and serve it
demo: runtime frontend
	$(PY) -m backend.cli demo

## test: lint, type-check and run every test (unit, API, workers, PostgreSQL, browser)
test: venv frontend chromium lint typecheck pytest

runtime: $(RUNTIME_STAMP)
$(RUNTIME_STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv .venv
	# uv when it installs, pip otherwise (.ci/pyinstall says why). torch first, pinned to the
	# CPU build on this disk; it is named again so that nothing later may replace it.
	python3 .ci/pyinstall $(PY) torch==2.13.0
	python3 .ci/pyinstall $(PY) torch==2.13.0 -e .
	touch $@

venv: $(STAMP)
$(STAMP): $(RUNTIME_STAMP) pyproject.toml
	python3 .ci/pyinstall $(PY) torch==2.13.0 -e ".[dev]"
	touch $@

frontend: frontend/dist/index.html
frontend/node_modules/.stamp: frontend/package-lock.json
	cd frontend && npm ci --no-audit --no-fund --loglevel=error
	touch $@
frontend/dist/index.html: $(RUNTIME_STAMP) frontend/node_modules/.stamp $(FRONT_SRC) $(BACKEND_SRC)
	$(PY) -m backend.openapi frontend/openapi.json
	cd frontend && npm run build
	touch $@

chromium:
	@command -v chromium >/dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; }

lint: venv
	.venv/bin/ruff check $(PY_PATHS)
	.venv/bin/ruff format --check $(PY_PATHS)
	# import contracts in pyproject [tool.importlinter] (docs/architecture.md)
	PYTHONPATH=$(CURDIR) .venv/bin/lint-imports

typecheck: venv
	.venv/bin/mypy

pytest: venv
	.venv/bin/pytest -n $(PYTEST_WORKERS) --dist loadgroup

serve: runtime frontend
	$(PY) -m backend.cli serve

worker: runtime
	$(PY) -m backend.cli worker

clean:
	rm -rf .venv frontend/node_modules frontend/dist data
