# The two commands of the README: `make demo` (the main job) and `make test`. Both build what they need
# on first use: the virtual environment .venv (Python >= 3.11), and for the tests the Debian packages of
# the optional parts (scripts/system-deps.sh: ROS 1, Chromium, sample footage), a ROS venv on Debian's
# Python and MediaPipe's environment for video input.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
ROS_VENV := .venv-ros

# numba renews a kernel's disk cache when the kernel's own file changes, not when a kernel it calls from
# another file does: before the tests and benchmarks, drop every cache older than the newest source file
DROP_STALE_CACHES := find src -name '*.nb[ic]' ! -newer "$$(ls -t $$(find src -name '*.py') | head -1)" -delete

.PHONY: demo test bench system-deps camera-env clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $@

$(VENV)/.bench: $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e ".[test,bench]"
	touch $@

# rospy comes from Debian's packages, built for Debian's Python: the ROS node runs in a venv made from it
$(ROS_VENV)/.installed: pyproject.toml
	/usr/bin/python3 -m venv --system-site-packages $(ROS_VENV)
	$(ROS_VENV)/bin/python -m pip install --quiet -e .
	touch $@

system-deps:
	scripts/system-deps.sh

# videos and cameras: MediaPipe 0.10.21 (numpy<2, its pose model inside the wheel) in its own environment,
# ~/.cache/naomimic/mediapipe-0.10.21 (or $$NAOMIMIC_MEDIAPIPE_VENV); made once, reused
camera-env: $(VENV)/.installed
	$(BIN)/naomimic camera-setup

demo: $(VENV)/.installed
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/naomimic demo

test: $(VENV)/.installed system-deps camera-env
	@if [ -x /usr/bin/roscore ]; then $(MAKE) --no-print-directory $(ROS_VENV)/.installed; fi
	@$(DROP_STALE_CACHES)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/python -m pytest -q -n 2

bench: $(VENV)/.bench
	@$(DROP_STALE_CACHES)
	$(BIN)/python bench/run.py
	$(BIN)/python bench/parse.py
	$(BIN)/python bench/balance.py
	$(BIN)/python bench/settling.py
	$(BIN)/python bench/latency.py

clean:
	rm -rf $(VENV) $(ROS_VENV) out
