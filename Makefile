# Two commands from a fresh clone: `make demo` and `make test`. Both set up .venv first.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.rendspace-installed
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test test-quick lint hooks bench docs-figures screenshots clean

EGL_DEBS     := libegl1 libegl-mesa0 libgl1-mesa-dri libgles2
BROWSER_DEBS := chromium

$(STAMP): pyproject.toml
	bash scripts/ensure-debs.sh $(EGL_DEBS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test]"
	# compile the numba kernels once into the user cache, so no command pays it (rendspace warmup)
	$(VENV)/bin/rendspace warmup
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(VENV)/bin/rendspace demo -o demo_out --force

test: setup
	bash scripts/ensure-debs.sh $(BROWSER_DEBS)
	$(PY) -m pytest

# the subset for a save-and-check loop: no browser, no bench, no renders of seconds each
test-quick: setup
	$(PY) -m pytest -q -m "not slow"

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

hooks: setup
	$(PY) -m pip install -q pre-commit
	$(VENV)/bin/pre-commit install --hook-type pre-commit --hook-type pre-push

bench: setup
	$(VENV)/bin/rendspace bench

docs-figures: setup
	$(PY) -m pip install -q -e ".[docs]"
	$(PY) docs/make_figures.py

screenshots: setup
	bash scripts/ensure-debs.sh $(BROWSER_DEBS)
	$(PY) docs/make_screenshots.py

clean:
	rm -rf demo_out .pytest_cache
