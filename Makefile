# One entry point for people and CI. Every target creates the virtual environment when it is missing.
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO   ?= demo-out

.PHONY: venv test lint demo bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(PY) -m ruff check leafusd tests bench

test: $(STAMP) lint
	$(PY) -m pytest -q

# Until `leafusd demo` exists, the demo runs the stages that exist: synthesize footage, then extract features.
demo: $(STAMP)
	$(VENV)/bin/leafusd synth $(DEMO)/footage --clips 12 --seed 1
	$(VENV)/bin/leafusd extract $(DEMO)/footage -o $(DEMO)/features.json
	$(VENV)/bin/leafusd check-features $(DEMO)/features.json --truth $(DEMO)/footage/truth.json

bench: $(STAMP)
	$(PY) bench/extract_accuracy.py
	$(PY) bench/extract_speed.py

clean:
	rm -rf $(VENV) $(DEMO) .pytest_cache
