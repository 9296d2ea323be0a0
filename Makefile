# Fresh machine: `make demo` runs the main job, `make test` runs every test.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup test demo bench clean

setup: $(STAMP)

$(STAMP): requirements.txt requirements-test.txt requirements-ros.txt setup.py package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt -r requirements-test.txt -r requirements-ros.txt
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

test: setup
	$(PY) -m pytest -q test

DEMO_DIR ?= runs/demo-$(shell date +%Y%m%d-%H%M%S)

# The deployed-robot setting (one uninterrupted stream per batch) with the preset tuned for this fault.
demo: setup
	$(PY) -m dpo_ros.bringup robot-adaptation --algo dpo-nav --batch-mode continuous --out $(DEMO_DIR)

bench: setup
	$(PY) -m dpo_ros.bench

clean:
	rm -rf $(VENV) build install log
