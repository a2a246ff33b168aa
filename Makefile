# Two commands from a fresh clone: `make demo` and `make test`. Both set up .venv first.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.rendspace-installed
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test bench docs-figures clean

$(STAMP): pyproject.toml
	bash scripts/ensure-egl.sh
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test]"
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(VENV)/bin/rendspace demo -o demo_out --force

test: setup
	$(PY) -m pytest

bench: setup
	$(VENV)/bin/rendspace bench

docs-figures: setup
	$(PY) docs/make_figures.py

clean:
	rm -rf demo_out .pytest_cache
