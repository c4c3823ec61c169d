# Two commands on a fresh machine: `make demo` and `make test`. Both create .venv and
# install the package into it on first use; later runs rebuild incrementally.
# `make lab` adds JupyterLab and a `peclet` kernel to .venv and starts it.
SHELL   := /bin/bash
PY      ?= python3
VENV    := .venv
VPY     := $(VENV)/bin/python
STAMP   := $(VENV)/.deps-stamp
BUILD   := build/venv
SOURCES := $(shell find cpp python -type f \( -name '*.cpp' -o -name '*.h' -o -name '*.py' -o -name 'CMakeLists.txt' -o -name '*.cmake' \)) CMakeLists.txt pyproject.toml
INSTALLED := $(VENV)/.peclet-stamp
LAB     := $(VENV)/.lab-stamp
LAB_ARGS ?=

.PHONY: demo test install lab bench clean

$(STAMP): requirements-dev.txt
	@echo "setting up $(VENV): the build tools and the libraries the page and the tests use..."
	test -x $(VPY) || $(PY) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q -r requirements-dev.txt
	touch $@

# What the build does shows as scikit-build-core's stages (*** ...) and ninja's progress
# lines ([12/40] ...); pip's full output goes to build/install.log (shown if it fails).
$(INSTALLED): $(STAMP) $(SOURCES)
	@echo "building peclet (C++, ~3 min on 2 cores the first time; later only what changed)..."
	@mkdir -p build
	@set -o pipefail; $(VPY) -m pip install -v --no-build-isolation --no-deps -Cbuild-dir=$(BUILD) . 2>&1 \
	  | tee build/install.log | { grep --line-buffered -E '^ *(\[[0-9]+/[0-9]+\] |\*\*\* )' || true; } \
	  || { tail -n 40 build/install.log; echo "the build failed: build/install.log has its output"; exit 1; }
	@echo "peclet installed into $(VENV)"
	@touch $@

install: $(INSTALLED)

# a page of examples/ (default: the stirred column at full scale; `make demo PAGE=calibration`):
# executes every cell, writes index.html beside it
PAGE    ?= stirred-column
demo: $(INSTALLED)
	$(VPY) tools/render_page.py examples/$(PAGE)/index.qmd

test: $(INSTALLED)
	$(VPY) -m pytest

# Notebooks: JupyterLab and ipywidgets (tqdm's progress widget) in .venv, and a kernel
# named `peclet` that runs .venv's Python, registered inside .venv (--sys-prefix).
$(LAB): $(INSTALLED)
	@echo "installing JupyterLab and ipywidgets into $(VENV)..."
	$(VPY) -m pip install -q "jupyterlab>=4" "ipywidgets>=8"
	$(VPY) -m ipykernel install --sys-prefix --name peclet --display-name "Python (peclet)"
	touch $@

lab: $(LAB)
	$(VENV)/bin/jupyter lab $(LAB_ARGS)

# the page's column at 1 and 2 threads (benchmarks/results/<host>-column.json) and the silo
# discharge (benchmarks/silo.py), then docs/performance.md's tables rendered from the results
bench: $(INSTALLED)
	$(VPY) benchmarks/column.py
	$(VPY) benchmarks/silo.py
	$(VPY) tools/perf/render_performance.py

clean:
	rm -rf build $(VENV)
