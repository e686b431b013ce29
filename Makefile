VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: venv run test fuzz lint format bench clean

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[dev]"
	touch $@

venv: $(VENV)/.installed

run: venv
	mkdir -p runs
	$(VENV)/bin/coop-manip run cb-ants --out runs/cb-ants.mcap --force

test: venv
	$(VENV)/bin/ruff check coop_manip tests tools
	$(VENV)/bin/ruff format --check coop_manip tests tools
	$(PY) -m pytest -q

fuzz: venv
	HYPOTHESIS_PROFILE=fuzz $(PY) -m pytest -q tests/test_fuzz.py

lint: venv
	$(VENV)/bin/ruff check coop_manip tests tools

format: venv
	$(VENV)/bin/ruff format coop_manip tests tools
	$(VENV)/bin/ruff check --fix coop_manip tests tools

bench: venv
	$(PY) tools/bench.py

clean:
	rm -rf $(VENV) runs build *.egg-info
