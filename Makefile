# aina-pipe — every target sets itself up (venv, pinned packages, Debian libraries when root).
# Make variables map onto Hydra overrides: TASK=drawer -> task=drawer; ARGS="track.num_points=300" passes more.

PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
TASK   ?= toaster
PRESET ?=
JOBS   ?= 2
STAGE  ?=
ITEM   ?=
DEMO   ?= $(ITEM)
ARGS   ?=
VARIANT ?=
OVERRIDES = task=$(TASK) $(if $(PRESET),preset=$(PRESET)) $(if $(VARIANT),variant=$(VARIANT)) $(ARGS)
# Debian libraries the pinned wheels load at run time (checked with dpkg, installed when root):
# OpenMP for numpy/scipy wheels, EGL + Mesa (llvmpipe) for MuJoCo offscreen rendering, libusb for open3d.
DEBIAN_LIBS ?= libgomp1 libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libusb-1.0-0

# LeRobot's own venv (its pins clash with ours: requirements-lerobot.txt); aina_pipe/export/lerobot_env.py looks here
LEROBOT_VENV  := .venv-lerobot
LEROBOT_STAMP := $(LEROBOT_VENV)/.installed
# FFmpeg's shared libraries: torchcodec, LeRobot's video decoder, loads them from the system
LEROBOT_DEBIAN_LIBS ?= libavdevice59 libavfilter8 libavformat59 libavcodec59 libavutil57 libswscale6 libswresample4

.PHONY: setup system-libs lerobot-venv dataset stage inspect train eval ablation export status test test-lerobot bench bench-full bench-docs chaos clean

setup: $(STAMP)

lerobot-venv: $(LEROBOT_STAMP)   ## LeRobot 0.4.4 and its pinned torch (~4 GB download, 8.3 GB on disk; ~17 min here)
	@$(MAKE) --no-print-directory system-libs DEBIAN_LIBS="$(LEROBOT_DEBIAN_LIBS)"

$(LEROBOT_STAMP): requirements-lerobot.txt
	@test -x $(LEROBOT_VENV)/bin/python || $(PYTHON) -m venv $(LEROBOT_VENV)
	$(LEROBOT_VENV)/bin/python -m pip install -q --disable-pip-version-check -r requirements-lerobot.txt
	@sha256sum requirements-lerobot.txt > $(LEROBOT_STAMP)

$(STAMP): requirements.txt requirements-nodeps.txt pyproject.toml
	@$(MAKE) --no-print-directory system-libs
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -r requirements.txt
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps -r requirements-nodeps.txt
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $(STAMP)

system-libs:
	@missing=""; for p in $(DEBIAN_LIBS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -z "$$missing" ]; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "installing Debian packages:$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing >/dev/null; \
	else \
	  echo "missing Debian packages:$$missing — install them with: sudo apt-get install$$missing" >&2; exit 1; \
	fi

dataset: setup            ## every stage up to the training set, cached
	$(BIN)/aina run dataset $(OVERRIDES) -j $(JOBS)

stage: setup              ## recompute one stage (STAGE=...), and only what depends on it
	@test -n "$(STAGE)" || { echo "usage: make stage STAGE=<stage> TASK=<task> [ITEM=<glob>]" >&2; exit 2; }
	$(BIN)/aina run $(STAGE) --force $(STAGE) $(if $(ITEM),--items '$(ITEM)') $(OVERRIDES) -j $(JOBS)

inspect: setup            ## log STAGE for DEMO=<recording> (no DEMO: every item, overlaid) to Rerun (.rrd; SPAWN=1 opens the viewer)
	@test -n "$(STAGE)" || { echo "usage: make inspect STAGE=<stage> [DEMO=<recording>] TASK=<task>" >&2; exit 2; }
	$(BIN)/aina inspect $(STAGE) $(DEMO) $(OVERRIDES) $(if $(SPAWN),--spawn)

train: setup
	$(BIN)/aina run train $(OVERRIDES) -j $(JOBS)

eval: setup
	$(BIN)/aina run evaluate $(OVERRIDES) -j $(JOBS)

ablation: setup           ## the paper's Table I in simulation: every dataset variant trained + evaluated on the same seeds
	$(BIN)/python -m aina_pipe.evaluation.ablation $(OVERRIDES) -j $(JOBS)

export: setup lerobot-venv  ## the training set and the robot executing it as LeRobot datasets (builds what they need)
	$(BIN)/aina run export $(OVERRIDES) -j $(JOBS)
	$(BIN)/aina export lerobot $(OVERRIDES)

status: setup
	$(BIN)/aina status $(OVERRIDES)

test: setup
	$(BIN)/python -m pytest -q

test-lerobot: setup lerobot-venv  ## the LeRobot export tests, with LeRobot's venv built first
	AINA_LEROBOT_TESTS=1 $(BIN)/python -m pytest -q tests/export/test_lerobot_export.py

bench: setup              ## the default tier (<= 15 min on 2 cores) to benchmarks/results.json, then docs/benchmarks.md
	$(BIN)/python benchmarks/run.py --tier default $(ARGS)
	$(BIN)/python benchmarks/docs.py

bench-full: setup         ## the full tier (hours) to benchmarks/results-full.json, then docs/benchmarks.md
	$(BIN)/python benchmarks/run.py --tier full $(ARGS)
	$(BIN)/python benchmarks/docs.py

bench-docs:               ## docs/benchmarks.md from the benchmark JSON (no setup: the standard library only)
	$(PYTHON) benchmarks/docs.py

chaos: setup              ## kill, corrupt and misuse the toy project; a table of tried / survived / lost
	$(BIN)/python tests/chaos/run.py $(ARGS)

clean:                    ## the venvs and the default cache (not a shared cache.dir elsewhere)
	rm -rf $(VENV) $(LEROBOT_VENV) .aina-cache .pytest_cache .hypothesis
