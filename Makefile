# ciscvx_ros developer entry points. Everything installs into .venv/ (git-ignored) from pinned
# versions; each step re-runs only when its inputs changed.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
ABS_VENV := $(abspath $(VENV))

# ament_index_python and the interface build find packages through this prefix.
export AMENT_PREFIX_PATH := $(ABS_VENV)
# JAX/XLA on 2 cores deadlocks in vmapped RK loops with the concurrency-optimized scheduler.
export XLA_FLAGS := --xla_cpu_enable_concurrency_optimized_scheduler=false
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export PYTHONUNBUFFERED := 1

SOURCES := $(shell find ciscvx_core ciscvx_ros config launch -type f \( -name '*.py' -o -name '*.xml' \
             -o -name '*.yaml' -o -name '*.rviz' \) 2>/dev/null) setup.py setup.cfg package.xml resource/ciscvx_ros
IFACES := $(shell find msg_defs -type f 2>/dev/null)
TF2_MSGS := $(shell find third_party/tf2_msgs -type f 2>/dev/null)

.PHONY: setup test lint demo clean bench bench-solve library track-bench

setup: $(VENV)/.stamp-install

$(VENV)/.stamp-system: scripts/setup_system.sh
	@mkdir -p $(VENV)
	bash scripts/setup_system.sh
	@touch $@

$(VENV)/.stamp-deps: requirements.txt requirements-core.txt $(VENV)/.stamp-system
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt
	@touch $@

# msg_defs (ament_cmake package ciscvx_interfaces) built with plain CMake into the venv prefix.
$(VENV)/.stamp-interfaces: $(VENV)/.stamp-deps $(IFACES)
	@mkdir -p $(VENV)/build
	cmake -S msg_defs -B $(VENV)/build/msg_defs -DCMAKE_INSTALL_PREFIX=$(ABS_VENV) \
	  -DPython3_EXECUTABLE=$(ABS_VENV)/bin/python -DBUILD_TESTING=OFF \
	  -DCMAKE_BUILD_TYPE=Release > $(VENV)/build/msg_defs.log 2>&1 \
	  || { tail -40 $(VENV)/build/msg_defs.log; exit 1; }
	cmake --build $(VENV)/build/msg_defs -j2 >> $(VENV)/build/msg_defs.log 2>&1 \
	  || { tail -40 $(VENV)/build/msg_defs.log; exit 1; }
	cmake --install $(VENV)/build/msg_defs >> $(VENV)/build/msg_defs.log 2>&1 \
	  || { tail -40 $(VENV)/build/msg_defs.log; exit 1; }
	@touch $@

# tf2_msgs/TFMessage (the tracker's /tf): the PyPI wheels have no tf2_msgs, so a wire-identical
# stand-in (third_party/tf2_msgs, COLCON_IGNORE'd: a real Jazzy install has its own) is built
# into the venv prefix the same way.
$(VENV)/.stamp-tf2-msgs: $(VENV)/.stamp-deps $(TF2_MSGS)
	@mkdir -p $(VENV)/build
	cmake -S third_party/tf2_msgs -B $(VENV)/build/tf2_msgs -DCMAKE_INSTALL_PREFIX=$(ABS_VENV) \
	  -DPython3_EXECUTABLE=$(ABS_VENV)/bin/python -DBUILD_TESTING=OFF \
	  -DCMAKE_BUILD_TYPE=Release > $(VENV)/build/tf2_msgs.log 2>&1 \
	  || { tail -40 $(VENV)/build/tf2_msgs.log; exit 1; }
	cmake --build $(VENV)/build/tf2_msgs -j2 >> $(VENV)/build/tf2_msgs.log 2>&1 \
	  || { tail -40 $(VENV)/build/tf2_msgs.log; exit 1; }
	cmake --install $(VENV)/build/tf2_msgs >> $(VENV)/build/tf2_msgs.log 2>&1 \
	  || { tail -40 $(VENV)/build/tf2_msgs.log; exit 1; }
	@touch $@

# A real (non-editable) install: it puts package.xml, config and the ament-index marker under
# share/ and the executables on PATH. Tests import the working tree (python -m pytest from the repo).
$(VENV)/.stamp-install: $(VENV)/.stamp-interfaces $(VENV)/.stamp-tf2-msgs $(SOURCES)
	$(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation .
	@rm -rf build/lib build/bdist.* ciscvx_ros.egg-info
	@touch $@

test: setup
	$(PY) -m pytest test

# The README's first command: planner + tracker + a client in one process, one goal (the monopod
# on flat ground), progress per SCP iteration, a table at the end; outputs under out/demo/.
DEMO_ARGS ?=
demo: setup
	$(PY) -m ciscvx_ros.demo $(DEMO_ARGS)

# Benchmarks (not CI; many minutes): ours vs the CVXPY/OpenSCvx-style baseline, see benchmarks/.
BENCH_ROBOTS ?= monopod biped half_cheetah
BENCH_ARGS ?= --iterations 20 --nodes-list 10,15,30,60
bench: setup
	@mkdir -p out/bench
	set -eo pipefail; for r in $(BENCH_ROBOTS); do \
	  $(PY) -m benchmarks.bench_iteration --robot $$r $(BENCH_ARGS) --json out/bench/$$r.json \
	    | tee out/bench/$$r.txt; \
	done

# The solve benchmark (not CI; ~10 min with the biped): each task solved with the literal
# Algorithm 1 and with the new defaults, plus the cold/warm preload; see ciscvx_core/io/bench_solve.py.
BENCH_SOLVE_TASKS ?= config/monopod_reduced.yaml,config/monopod_flat.yaml,config/biped_sinusoid.yaml
bench-solve: setup
	@mkdir -p out
	$(PY) -m ciscvx_core bench-solve --tasks $(BENCH_SOLVE_TASKS) --json out/bench_solve.json

# A gait library (issue 21): the goals of a grid file solved on Ray's local cluster (one worker
# per core; LIBRARY_ARGS=--address ADDR for a running cluster), into out/library/ (index.json,
# goals/<id>/, library.html). A rerun skips the goals already done.
LIBRARY_GRID ?= config/library_monopod.yaml
LIBRARY_OUT ?= out/library
LIBRARY_ARGS ?=
library: setup
	$(PY) -m ciscvx_core batch --grid $(LIBRARY_GRID) --out $(LIBRARY_OUT) $(LIBRARY_ARGS)

# The tracking benchmark (not CI; many minutes): each shipped task solved once (plans kept under
# out/track_bench/) and tracked in MuJoCo with each controller; see ciscvx_core/control/track_command.py.
track-bench: setup
	@mkdir -p out/track_bench
	$(PY) -m ciscvx_core track-bench --plans out/track_bench --json out/track_bench.json

lint: setup
	$(PY) -m flake8 ciscvx_core ciscvx_ros test benchmarks launch setup.py

clean:
	rm -rf $(VENV) build install log *.egg-info

# HalfCheetah study (issue 6, paper Sec. VI-C): CI-SCvx solve, its predictive-sampling tracking
# and the predictive-sampling baseline (with its sweep), scored by Gymnasium's HalfCheetah-v5;
# with the shipped task ~20 min on 2 cores (measured: 1181 s; the baseline sweep ~7 min, then
# the solve, 629 + 23 SCP iterations, 661 s); CHEETAH_ARGS=--quick is a smoke test. Outputs
# under out/cheetah/ (cheetah.json, cheetah.html, frames).
CHEETAH_ARGS ?=
.PHONY: cheetah
cheetah: setup
	$(PY) -m ciscvx_core.experiments.half_cheetah --out out/cheetah $(CHEETAH_ARGS)
