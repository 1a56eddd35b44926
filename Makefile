PY ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
AGENT ?= bfpp_cam
ROUTES ?= scenarios/workzoneplan228.xml
WORKERS ?= 2
export SDL_VIDEODRIVER ?= offscreen

.PHONY: install test scenarios validate bench compare clean

$(BIN)/python:
	$(PY) -m venv $(VENV) || python3 -m venv $(VENV)

# EGL + Mesa for the headless OpenGL sensors (wzbench.sensors); skipped when already present or not root
# Debian's chromium for tests/test_report_browser.py (headless), likewise
EGL_DEBS := libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1

install: $(BIN)/python
	@ldconfig -p | grep -q 'libEGL.so.1 ' && ldconfig -p | grep -q 'libgbm.so.1 ' || \
		{ [ "$$(id -u)" = 0 ] && apt-get update -qq && apt-get install -y -qq $(EGL_DEBS) >/dev/null; } || \
		echo "warning: install the Debian packages $(EGL_DEBS) for the camera / LiDAR sensors"
	@command -v chromium >/dev/null || \
		{ [ "$$(id -u)" = 0 ] && apt-get update -qq && apt-get install -y -qq chromium >/dev/null; } || \
		echo "warning: install Debian's chromium (apt-get install chromium) for the report's browser test"
	$(BIN)/pip install -q --upgrade pip >/dev/null
	$(BIN)/pip install -q -e ".[test,ray,carla]"

test: install
	$(BIN)/python -m pytest

scenarios: install
	$(BIN)/wzbench scenarios build

validate: install
	$(BIN)/wzbench scenarios validate

bench: install
	$(BIN)/wzbench run --agent $(AGENT) --routes $(ROUTES) --workers $(WORKERS) --resume --out results/$(AGENT)

# make compare A=results/expert B=results/map_follower (or A=expert B=map_follower) [INTERSECT=1] [RESAMPLES=N] [SEED=S]
_rdir = $(if $(wildcard $(1)/.),$(patsubst %/,%,$(1)),results/$(patsubst %/,%,$(1)))
compare: install
	@test -n "$(A)" -a -n "$(B)" || { echo "usage: make compare A=results/x B=results/y"; exit 2; }
	$(BIN)/wzbench compare $(call _rdir,$(A)) $(call _rdir,$(B)) $(if $(INTERSECT),--intersect) \
		--resamples $(or $(RESAMPLES),10000) --seed $(or $(SEED),0) \
		--out results/compare_$(notdir $(call _rdir,$(A)))_vs_$(notdir $(call _rdir,$(B)))

clean:
	rm -rf $(VENV) build *.egg-info
