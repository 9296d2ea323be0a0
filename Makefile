# Fresh machine: `make demo` runs the main job, `make test` runs every test.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup test test-stress demo bench mutation clean

setup: $(STAMP)

$(STAMP): requirements.txt requirements-test.txt requirements-ros.txt requirements-cluster.txt setup.py package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt -r requirements-test.txt -r requirements-ros.txt \
		-r requirements-cluster.txt
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

# pytest-xdist workers, one per core of the 2-core machines this runs on; each test file runs on one worker (its
# module fixtures built once), and the ROS tests of two workers use disjoint domain ids (test/ros_harness.py).
TEST_WORKERS ?= 2

test: setup
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile test

STRESS_RUNS ?= 5
STRESS_HOGS ?= 2
# Test files to repeat (default: every test file that starts ROS nodes, found by tools/stress_ros_tests.py).
STRESS_FILES ?=

# The ROS tests STRESS_RUNS times in a row beside STRESS_HOGS busy-loop processes, with each test's failure
# count (docs/testing.md); run it inside `unshare -n`, like `make test`.
test-stress: setup
	$(PY) tools/stress_ros_tests.py --runs $(STRESS_RUNS) --hogs $(STRESS_HOGS) $(STRESS_FILES)

DEMO_DIR ?= runs/demo-$(shell date +%Y%m%d-%H%M%S)

# The compass-fault adaptation over ROS 2 with the task's default settings (config/tasks/robot_adaptation.yaml).
demo: setup
	$(PY) -m dpo_ros.bringup robot-adaptation --out $(DEMO_DIR)

bench: setup
	$(PY) -m dpo_ros.bench

MUTATION_STAMP := $(VENV)/.mutation-installed
MUTATION_CHILDREN ?= 2
# mutmut name patterns to check only some mutants, e.g. MUTANTS='dpo_ros.core.grid.*' (default: all).
MUTANTS ?=

$(MUTATION_STAMP): $(STAMP) requirements-mutation.txt
	$(PY) -m pip install --quiet -r requirements-mutation.txt
	touch $(MUTATION_STAMP)

# Mutation testing of dpo_ros/core and the θ validation (setup.cfg [mutmut], docs/testing.md); not in `make test`.
# One BLAS thread per test process: the mutmut children already fill the cores.
mutation: $(MUTATION_STAMP)
	OPENBLAS_NUM_THREADS=1 nice -n 10 $(VENV)/bin/mutmut run --max-children $(MUTATION_CHILDREN) $(MUTANTS) > mutation-run.log 2>&1 \
		|| (tail -c 3000 mutation-run.log; exit 1)
	$(PY) tools/mutation_report.py mutation-report.txt

clean:
	rm -rf $(VENV) build install log mutants
