# Two entry points, both documented in the README:
#   make demo   set up .venv and run the main job on a built-in example
#   make test   set up .venv and run the whole test suite (ruff, pytest, then the Blender matrix)
# and the parts: make extension (zips per platform and Blender range in dist/), make test-matrix,
# make lint (ruff only), make test-unit (pytest only), make kernels (the compiled kernels ahead of
# time, beside core/detect/kernels.py: nothing to do once built for the sources as they are).
# Downloads are cached under .cache/ (git-ignored), so a second run fetches nothing.

PYTHON311 ?= $(shell command -v python3.11 2>/dev/null || pyenv which python3.11 2>/dev/null)
VENV      := .venv
PY        := $(VENV)/bin/python
STAMP     := $(VENV)/.installed
export PIP_CACHE_DIR := $(CURDIR)/.cache/pip
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: demo test lint test-unit test-matrix extension venv kernels clean

venv: $(STAMP)

$(STAMP): requirements-dev.txt
	@test -n "$(PYTHON311)" || { echo "error: Python 3.11 not found (pyenv install 3.11)"; exit 2; }
	$(PYTHON311) -m venv $(VENV)
	$(PY) -m pip install -q -r requirements-dev.txt
	@touch $@

kernels: $(STAMP)
	$(PY) tools/build_kernels.py

demo: kernels
	$(PY) tools/demo.py

test: lint test-unit test-matrix

lint: $(STAMP)
	$(PY) -m ruff check .

test-unit: kernels
	$(PY) -m pytest

extension: $(STAMP)
	$(PY) tools/build_extension.py

test-matrix: extension
	$(PY) tools/test_matrix.py

clean:
	rm -rf build dist .pytest_cache core/detect/_sharp_kernels_*
