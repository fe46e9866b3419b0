"""The module map of the README's layout section, kept true.

The layers themselves, and pxr held to the USD modules, are import-linter contracts in ``pyproject.toml``, checked
by ``make lint``. Here: that their reader sees imports inside functions (most of leafusd's heavy imports are
deferred), the format registry's ``"module:name"`` references, which no import statement shows, and the one
import that used to run up the layers.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def contract(name: str) -> dict:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    return next(c for c in config["contracts"] if c["name"] == name)


def layer_of(module: str) -> int:
    """The index of ``module``'s layer in the layers contract (top first), by its child of ``leafusd``."""
    child = module.split(".")[1]
    layers = contract("the layers")["layers"]
    return next(i for i, layer in enumerate(layers) if child in [m.strip() for m in layer.split(":")])


def test_the_contracts_see_imports_inside_functions():
    """grimp, which import-linter reads the imports with, must count a deferred import, or the contracts could not
    fail on one."""
    import grimp

    graph = grimp.build_graph("leafusd")
    assert graph.direct_import_exists(importer="leafusd.render", imported="leafusd.files.gif")  # inside write_frames


def test_the_registry_names_only_format_modules():
    from leafusd import exchange

    refs = [r for f in exchange.formats() for r in (f.writer, f.reader, f.validator) if isinstance(r, str)]
    assert refs
    for ref in refs:
        module, _, attr = ref.partition(":")
        assert module.startswith("leafusd.exchange.") and layer_of(module) == layer_of("leafusd.exchange"), ref
        assert callable(getattr(__import__(module, fromlist=[attr]), attr)), ref


def test_file_io_sits_below_the_formats_and_the_core():
    assert layer_of("leafusd.files.jsonio") > layer_of("leafusd.features") > layer_of("leafusd.exchange")


def loaded_by(statement: str) -> list[str]:
    code = f"import sys\n{statement}\nprint(' '.join(sorted(m for m in sys.modules if m.startswith('leafusd'))))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_the_core_loads_no_format():
    """The core and learn take their rounding from the foundation, not from the formats package and its registry."""
    assert loaded_by("import leafusd.features") == ["leafusd", "leafusd.features"]
    for module in ("leafusd.records", "leafusd.learn"):
        loaded = loaded_by(f"import {module}")
        assert module in loaded and "leafusd.numeric" in loaded
        assert [m for m in loaded if m.startswith("leafusd.exchange")] == [], module


def test_the_python_api_keeps_jsonio_where_it_was_documented():
    from leafusd.exchange import jsonio as exchange_jsonio
    from leafusd.files import jsonio

    assert exchange_jsonio is jsonio
    api = (ROOT / "docs" / "python-api.md").read_text()
    assert "from leafusd.files import jsonio" in api and "from leafusd.exchange import jsonio" in api
    assert "leafusd.files.jsonio" not in loaded_by("import leafusd.exchange")  # on use only, as before
