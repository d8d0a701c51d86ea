# The two Quick start commands: `make demo` (the closed-loop demo) and `make test` (the suite).
# Each sets up .venv (pinned PyPI wheels of ROS 2 Jazzy, no ROS install needed) when missing.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.cjf-installed

# The wheels re-exec Python once to set LD_LIBRARY_PATH; never inherit another venv's setting.
unexport _ROS_WHEELS_BOOTSTRAP_COMPLETE
unexport LD_LIBRARY_PATH
export PYTHONPATH := $(CURDIR)
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PYTHONUNBUFFERED := 1

.PHONY: demo test test-slow fuzz bench sweep lint setup clean

$(STAMP): requirements.txt constraints.txt
	@tools/check_platform.sh $(PYTHON)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements.txt -c constraints.txt
	@touch $@

setup: $(STAMP)

demo: $(STAMP)
	$(PY) -m collab_joint_force.demo $(ARGS)

test: $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS)

test-slow: $(STAMP)
	@command -v nft >/dev/null || { apt-get update -qq && apt-get install -y -qq nftables; }
	$(PY) -m pytest -m slow $(PYTEST_ARGS)

# the safety invariants over random scenarios with fresh seeds (issue 24): ARGS='--minutes 30'
fuzz: $(STAMP)
	$(PY) tools/fuzz_safety.py $(ARGS)

bench: $(STAMP)
	$(PY) -m collab_joint_force.bench $(ARGS)

sweep: $(STAMP)
	$(PY) -m collab_joint_force.sweep $(ARGS)

lint: $(STAMP)
	$(PY) -m flake8 collab_joint_force test setup.py launch

clean:
	rm -rf $(VENV) build install log out
