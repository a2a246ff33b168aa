# Two commands from a fresh clone: `make demo` and `make test`. Both set up .venv first.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.rendspace-installed
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test bench docs-figures screenshots clean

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
