# Everything a fresh machine needs: `make demo` and `make test` create the venv and install.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test demo lint format clean

install: $(STAMP)

# torch==2.13.0 first: it is a CPU wheel on this machine's disk; a plain `torch`
# requirement would otherwise pull a multi-GB CUDA build.
$(STAMP): pyproject.toml setup.py
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -c "import torch" 2>/dev/null || $(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e ".[dev]"
	touch $(STAMP)

# Tool caches stay out of the repository (ours go to the XDG cache dir).
test: install
	$(BIN)/ruff check --no-cache .
	$(BIN)/python -m pytest -p no:cacheprovider

demo: install
	$(BIN)/semgrasp-env demo

lint: install
	$(BIN)/ruff check --no-cache .
	$(BIN)/ruff format --no-cache --check .

format: install
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .ruff_cache
