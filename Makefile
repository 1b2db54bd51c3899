# Two commands for a fresh machine: `make demo` (main job) and `make test` (the suite). Both set up .venv if missing.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: setup demo study study-ablations test lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --upgrade pip
	$(VENV)/bin/pip install torch==2.13.0
	$(VENV)/bin/pip install -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(PY) vla_scripts/run_demo.py --out runs/demo

# the testbed study, full preset (issue 18: sized for <= 4 hours on 2 cores; resumes from its done markers)
study: $(STAMP)
	$(PY) vla_scripts/run_study.py --preset full --out runs/study --levers docs/results/testbed_levers.jsonl

# the full study plus the ablation rows (K, timestamp jitter, scheduled sampling), in the same folder
study-ablations: $(STAMP)
	$(PY) vla_scripts/run_study.py --preset ablations --out runs/study --levers docs/results/testbed_levers.jsonl \
		--publish docs/results/testbed.md

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check prismatic_cab vla_scripts tests

clean:
	rm -rf $(VENV) runs .pytest_cache
