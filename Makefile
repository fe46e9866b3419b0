# One entry point for people and CI. Every target creates the virtual environment when it is missing.
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO   ?= demo-out

.PHONY: venv engines test test-fast lint docs wheel-quickstart demo bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

# The engine-side consumers of the glTF tests: tinygltf and chromium (apt), and the Khronos validator, three.js and
# playwright-core (npm).
engines:
	bash tests/interop/setup_engines.sh

# ruff, and the layer map as import-linter contracts (pyproject.toml, [tool.importlinter])
lint: $(STAMP)
	$(PY) -m ruff check leafusd tests bench docs samples
	$(VENV)/bin/lint-imports

# The documentation site (Sphinx, MyST pages, the CLI reference from the parser), warnings as errors.
docs: $(STAMP)
	$(PY) -m sphinx -E -W --keep-going -n -q -b html docs docs/_build/html

test: $(STAMP) lint engines docs
	$(PY) -m pytest -q

# The tests that are neither slow nor interop (pytest markers): under 3 minutes on 2 busy cores, and no engines.
test-fast: $(STAMP) lint
	$(PY) -m pytest -q -m "not slow and not interop"

# The wheel in a fresh venv, and the README's quick start run with it outside the checkout (about 2-3 minutes).
wheel-quickstart: $(STAMP)
	PYTHON=$(PY) bash .ci/wheel_quickstart.sh

# The whole pipeline on the built-in sample (`leafusd demo --help`): about 3 minutes on 2 cores. The glTF
# validator it runs at the end comes from npm.
demo: $(STAMP)
	bash tests/interop/setup_engines.sh node
	$(VENV)/bin/leafusd demo -o $(DEMO)

bench: $(STAMP)
	$(PY) -m pip install -q -e '.[dev,bench]'
	$(PY) bench/extract_accuracy.py
	$(PY) bench/extract_speed.py
	$(PY) bench/learn_quality.py
	$(PY) bench/learn_speed.py
	$(PY) bench/learn_command.py
	$(PY) bench/validation_share.py
	$(PY) bench/big_features.py
	$(PY) bench/scene_scale.py
	$(PY) bench/export_usd.py
	$(PY) bench/export_gltf.py
	$(PY) bench/render_speed.py
	$(PY) bench/preview_load.py
	$(PY) bench/memory_estimates.py

clean:
	rm -rf $(VENV) $(DEMO) .pytest_cache tests/interop/node_modules docs/_build
