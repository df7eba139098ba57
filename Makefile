# make run  : set up .venv (if needed) and run the ROS 2 graph for two gait cycles, recording bags/<run>.mcap
# make test : set up .venv (if needed) and run the test suite
# make test-fast : the same without the ROS tests and the slow ones (pytest -m "not ros and not slow")
PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
# The stamp is keyed on the dependency pins and the package metadata, so an unchanged
# venv costs one hash and one file test.
DEPS_HASH := $(shell cat requirements.txt setup.py setup.cfg package.xml | sha256sum | cut -c1-16)
STAMP  := $(VENV)/.installed-$(DEPS_HASH)
ROS_ENV := ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

# The core's kernels compiled ahead of time (numba.pycc): rebuilt when their source changes.
AOT_SRC   := humanoid_gait/dynamics/jit_kernels.py humanoid_gait/control/jit_kernels.py humanoid_gait/gait/jit_kernels.py
AOT_STAMP := humanoid_gait/_aot_kernels.sha256

.PHONY: run test test-fast venv kernels clean-venv

venv: $(STAMP)

kernels: $(AOT_STAMP)

$(AOT_STAMP): $(STAMP) $(AOT_SRC)
	$(VPY) -m humanoid_gait.build_kernels

$(STAMP):
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	HUMANOID_GAIT_SKIP_AOT=1 $(VPY) -m pip install --quiet --disable-pip-version-check --no-deps -e .
	rm -f $(VENV)/.installed-*
	touch $@

run: $(STAMP) $(AOT_STAMP)
	mkdir -p bags
	$(ROS_ENV) $(VPY) -m humanoid_gait.bringup --bag-dir bags $(ARGS)

test: $(STAMP) $(AOT_STAMP)
	$(ROS_ENV) $(VPY) -m pytest -q test

test-fast: $(STAMP) $(AOT_STAMP)
	$(ROS_ENV) $(VPY) -m pytest -q -m "not ros and not slow" test

clean-venv:
	rm -rf $(VENV)
