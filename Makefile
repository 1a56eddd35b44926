PY ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
AGENT ?= expert
ROUTES ?= scenarios/workzoneplan228.xml
WORKERS ?= 2
export SDL_VIDEODRIVER ?= offscreen

.PHONY: install test scenarios validate bench compare clean

$(BIN)/python:
	$(PY) -m venv $(VENV) || python3 -m venv $(VENV)

install: $(BIN)/python
	$(BIN)/pip install -q --upgrade pip >/dev/null
	$(BIN)/pip install -q -e ".[test]"

test: install
	$(BIN)/python -m pytest

scenarios: install
	$(BIN)/wzbench scenarios build

validate: install
	$(BIN)/wzbench scenarios validate

bench: install
	$(BIN)/wzbench run --agent $(AGENT) --routes $(ROUTES) --workers $(WORKERS) --resume --out results/$(AGENT)

clean:
	rm -rf $(VENV) build *.egg-info
