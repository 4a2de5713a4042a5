# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
VENV ?= .venv
PY := $(VENV)/bin/python
PYTHON ?= python3
# DDS stays on loopback in every process started from here (tests, demo, scripts).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: demo test lint bench clean

$(VENV)/.installed: requirements.txt setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip 2>&1 | { grep -v 'is ignored: it is neither' || true; }
	$(PY) -m pip install -q -r requirements.txt 2>&1 | { grep -v 'is ignored: it is neither' || true; }
	$(PY) -m pip install -q --no-deps --no-build-isolation -e . 2>&1 | { grep -v 'is ignored: it is neither' || true; }
	$(PY) -c "import rclpy, torch, cv2, seeknet_core, sim_bridge, seeknet_ros"
	@# Build the nodes' compiled (numba) kernels once, cached beside the sources: the first
	@# start of the segmentation and tracking nodes then loads them (under a second) instead of
	@# compiling for 10-20 s.
	$(PY) -c "from seeknet_core.perception.assembly import compile_kernels; \
	    from seeknet_ros.tracking_node import compile_tracker; compile_kernels(); compile_tracker()"
	touch $@

demo: $(VENV)/.installed
	$(VENV)/bin/seeknet demo

test: $(VENV)/.installed
	$(PY) -m pytest -q --durations=15 test

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: $(VENV)/.installed
	for b in bench/*.py; do $(PY) $$b; done

clean:
	rm -rf $(VENV) build install log *.egg-info
