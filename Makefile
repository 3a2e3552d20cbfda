# One command sets the project up and runs its tests: `make test`.
PYTHON ?= python3.12
VENV ?= .venv

.PHONY: setup test lint bench

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --upgrade pip
	$(VENV)/bin/pip install -e ".[dev]"
	touch $@

test: setup
	MUJOCO_GL=egl $(VENV)/bin/pytest -q

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: setup
	MUJOCO_GL=egl $(VENV)/bin/python -m benchmarks
