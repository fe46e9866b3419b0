# One entry point for people and CI. Every target creates the virtual environment when it is missing.
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO   ?= demo-out

.PHONY: venv engines test lint demo bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

# The engine-side consumers of the glTF tests: tinygltf (apt) and the Khronos validator and three.js (npm).
engines:
	bash tests/interop/setup_engines.sh

lint: $(STAMP)
	$(PY) -m ruff check leafusd tests bench docs samples

test: $(STAMP) lint engines
	$(PY) -m pytest -q

# Until `leafusd demo` exists, the demo runs the stages that exist: synthesize footage, extract its features,
# compare them with the exact truth, learn patterns, plot them and the sample scene, and export it as USD.
demo: $(STAMP)
	$(VENV)/bin/leafusd synth $(DEMO)/footage --clips 12 --seed 1 --jobs 2
	$(VENV)/bin/leafusd extract $(DEMO)/footage -o $(DEMO)/features.json --jobs 2
	$(VENV)/bin/leafusd compare $(DEMO)/features.json $(DEMO)/footage/truth.json
	$(VENV)/bin/leafusd learn $(DEMO)/features.json -o $(DEMO)/patterns.json --networks 50 --seed 1
	$(VENV)/bin/leafusd plot $(DEMO)/patterns.json -o $(DEMO)/patterns.png --samples $(DEMO)/features.json
	$(VENV)/bin/leafusd plot samples/scenes/autumn_street.toml --patterns $(DEMO)/patterns.json -o $(DEMO)/tracks.png
	$(VENV)/bin/leafusd export $(DEMO)/patterns.json -o $(DEMO)/export --scene samples/scenes/autumn_street.toml --force

bench: $(STAMP)
	$(PY) -m pip install -q -e '.[dev,bench]'
	$(PY) bench/extract_accuracy.py
	$(PY) bench/extract_speed.py
	$(PY) bench/learn_quality.py
	$(PY) bench/learn_speed.py
	$(PY) bench/scene_scale.py
	$(PY) bench/export_usd.py
	$(PY) bench/export_gltf.py

clean:
	rm -rf $(VENV) $(DEMO) .pytest_cache tests/interop/node_modules
