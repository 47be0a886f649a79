# Everything a fresh machine needs: `make demo` and `make test` create the venv and install.
# Installs are locked: requirements/lock.txt holds the exact versions the README's figures
# were measured with. `make test-latest` runs the suite against the newest versions
# pyproject.toml allows (a second venv), so drift shows up as a named failure.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements/lock.txt
LATEST := .venv-latest
PYTEST := -m pytest -p no:cacheprovider

.PHONY: install test test-latest lock demo docs lint format clean

install: $(STAMP)

# torch==2.13.0 first: it is a CPU wheel on this machine's disk; a plain `torch`
# requirement would otherwise pull a multi-GB CUDA build.
$(STAMP): pyproject.toml setup.py $(LOCK)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -c "import torch" 2>/dev/null || $(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -c $(LOCK) -e ".[dev,ray]"
	touch $(STAMP)

# Needs: Python >= 3.10; for the rendering tests an OpenGL backend (Debian's libosmesa6
# with MUJOCO_GL=osmesa, or EGL; unset, the package picks osmesa where libOSMesa is, else
# egl); without a working one they skip with the reason (tests/conftest.py, needs_gl).
# Tool caches stay out of the repository (ours go to the XDG cache dir).
test: install
	$(BIN)/ruff check --no-cache .
	$(BIN)/python $(PYTEST)

# The newest versions pyproject.toml allows, in $(LATEST): the suite, after a list of what
# differs from the lock (requirements/drift.py). torch stays at the CPU wheel on disk
# (requirements/torch.txt): newer releases here are CUDA builds of several GB (2.14.1
# segfaulted in tests/test_policies.py when it was let in).
test-latest:
	test -x $(LATEST)/bin/python || $(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/python -c "import torch" 2>/dev/null || $(LATEST)/bin/python -m pip install -q torch==2.13.0
	$(LATEST)/bin/python -m pip install -q -c requirements/torch.txt --upgrade --upgrade-strategy eager -e ".[dev,docs,ray]"
	$(LATEST)/bin/python requirements/drift.py $(LOCK)
	$(LATEST)/bin/python $(PYTEST) || { echo "make test-latest: the suite fails with the newest allowed versions (listed above as differing from $(LOCK)); pin or fix them" >&2; exit 1; }

# Rewrite the lock from the venv that passed `make test-latest` (then re-measure figures).
lock:
	{ sed -n '1,3p' $(LOCK); $(LATEST)/bin/python -m pip freeze --exclude-editable | sed 's/+cpu//'; } > $(LOCK).new
	mv $(LOCK).new $(LOCK)

demo: install
	$(BIN)/semgrasp-env demo

# The documentation site (mkdocs-material + mkdocstrings) into site/: a strict build, so a
# broken internal link or anchor, or a docstring mkdocstrings cannot read, fails it.
# Offline: no plugin fetches anything.
DOCS_STAMP := $(VENV)/.docs-installed
$(DOCS_STAMP): $(STAMP) pyproject.toml $(LOCK)
	$(BIN)/python -m pip install -q -c $(LOCK) -e ".[dev,docs,ray]"
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

lint: install
	$(BIN)/ruff check --no-cache .
	$(BIN)/ruff format --no-cache --check .

format: install
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

clean:
	rm -rf $(VENV) $(LATEST) build dist site *.egg-info .pytest_cache .ruff_cache
