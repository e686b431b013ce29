VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: venv dev run test fuzz lint format bench clean

# `make run` installs what running needs; `make test` adds the test tools (the dev extra).
$(VENV)/.installed: pyproject.toml
	@echo "installing coop-manip into $(VENV) (about a minute the first time)"
	@python3 -m venv $(VENV)
	@$(PY) -m pip install -qq --disable-pip-version-check --upgrade pip
	@$(PY) -m pip install -qq --disable-pip-version-check -e .
	@touch $@

$(VENV)/.dev: $(VENV)/.installed
	@echo "installing the test tools (the dev extra) into $(VENV)"
	@$(PY) -m pip install -qq --disable-pip-version-check -e ".[dev]"
	@touch $@

venv: $(VENV)/.installed

dev: $(VENV)/.dev

run: venv
	mkdir -p runs
	$(VENV)/bin/coop-manip run cb-ants --out runs/cb-ants.mcap --force

test: dev
	$(VENV)/bin/ruff check coop_manip tests tools
	$(VENV)/bin/ruff format --check coop_manip tests tools
	$(PY) -m pytest -q

fuzz: dev
	HYPOTHESIS_PROFILE=fuzz $(PY) -m pytest -q tests/test_fuzz.py

lint: dev
	$(VENV)/bin/ruff check coop_manip tests tools

format: dev
	$(VENV)/bin/ruff format coop_manip tests tools
	$(VENV)/bin/ruff check --fix coop_manip tests tools

bench: venv
	$(PY) tools/bench.py

clean:
	rm -rf $(VENV) runs build *.egg-info
