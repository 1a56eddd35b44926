PY ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
AGENT ?= bfpp_cam
ROUTES ?= scenarios/workzoneplan228.xml
WORKERS ?= 2
REPS ?= 1
export SDL_VIDEODRIVER ?= offscreen
# exact versions of every dependency for Python 3.11 on x86-64 Linux (`make lock` regenerates it; docs/reproducibility.md)
LOCK := requirements.lock
PIP_VERSION := 26.3.1
PIP_TOOLS_VERSION := 7.7.0
LOCK_EXTRAS := --extra test --extra ray --extra carla

.PHONY: install lock test scenarios validate bench compare clean

$(BIN)/python:
	$(PY) -m venv $(VENV) || python3 -m venv $(VENV)

# EGL + Mesa for the headless OpenGL sensors (wzbench.sensors); skipped when already present or not root
# Debian's bubblewrap for the agent sandbox (wzbench run --isolation sandbox) and chromium for
# tests/test_report_browser.py (headless), likewise
EGL_DEBS := libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1

install: $(BIN)/python
	@ldconfig -p | grep -q 'libEGL.so.1 ' && ldconfig -p | grep -q 'libgbm.so.1 ' || \
		{ [ "$$(id -u)" = 0 ] && apt-get update -qq && apt-get install -y -qq $(EGL_DEBS) >/dev/null; } || \
		echo "warning: install the Debian packages $(EGL_DEBS) for the camera / LiDAR sensors"
	@command -v bwrap >/dev/null || \
		{ [ "$$(id -u)" = 0 ] && apt-get update -qq && apt-get install -y -qq bubblewrap >/dev/null; } || \
		echo "warning: install Debian's bubblewrap (apt-get install bubblewrap) to run agents sandboxed"
	@command -v chromium >/dev/null || \
		{ [ "$$(id -u)" = 0 ] && apt-get update -qq && apt-get install -y -qq chromium >/dev/null; } || \
		echo "warning: install Debian's chromium (apt-get install chromium) for the report's browser test"
	$(BIN)/pip install -q pip==$(PIP_VERSION) >/dev/null
	$(BIN)/pip install -q -r $(LOCK)
	$(BIN)/pip install -q --no-deps -e .

# regenerate the lock from pyproject.toml's ranges; pip-tools runs in its own venv, so the lock never lists it
lock:
	$(PY) -m venv .venv-lock
	.venv-lock/bin/pip install -q pip==$(PIP_VERSION) pip-tools==$(PIP_TOOLS_VERSION)
	.venv-lock/bin/pip-compile -q --strip-extras --allow-unsafe --no-emit-index-url --no-emit-find-links \
		$(LOCK_EXTRAS) -o $(LOCK) pyproject.toml

test: install
	$(BIN)/python -m pytest

scenarios: install
	$(BIN)/wzbench scenarios build

validate: install
	$(BIN)/wzbench scenarios validate

# make bench SUBSET=mini: only the routes of scenarios/subsets/mini.txt, into results/<agent>_mini
# make bench AGENT_CONFIG='{"weights": "runs/x/bfpp_cam_tiny.pt"}': the agent's config (JSON or a file's path)
SUBSET_FILE = scenarios/subsets/$(SUBSET).txt
bench: install
	$(if $(SUBSET),@test -f $(SUBSET_FILE) || { echo "no subset $(SUBSET_FILE)"; exit 2; })
	$(BIN)/wzbench run --agent $(AGENT) --routes $(ROUTES) --workers $(WORKERS) --repetitions $(REPS) --resume \
		$(if $(AGENT_CONFIG),--agent-config '$(AGENT_CONFIG)') \
		$(if $(SUBSET),--route-ids $(shell cat $(SUBSET_FILE) 2>/dev/null)) \
		--out results/$(AGENT)$(if $(SUBSET),_$(SUBSET))$(if $(filter-out 1,$(REPS)),_reps$(REPS))

# make compare A=results/expert B=results/map_follower (or A=expert B=map_follower) [INTERSECT=1] [RESAMPLES=N] [SEED=S]
_rdir = $(if $(wildcard $(1)/.),$(patsubst %/,%,$(1)),results/$(patsubst %/,%,$(1)))
compare: install
	@test -n "$(A)" -a -n "$(B)" || { echo "usage: make compare A=results/x B=results/y"; exit 2; }
	$(BIN)/wzbench compare $(call _rdir,$(A)) $(call _rdir,$(B)) $(if $(INTERSECT),--intersect) \
		--resamples $(or $(RESAMPLES),10000) --seed $(or $(SEED),0) \
		--out results/compare_$(notdir $(call _rdir,$(A)))_vs_$(notdir $(call _rdir,$(B)))

clean:
	rm -rf $(VENV) .venv-lock build *.egg-info
