"""The module map of the README's layout section, kept true: no module imports a layer above its own.

Imports are read from the source with ``ast``, function-level ones included (most of leafusd's heavy imports
are deferred), so a lazy import cannot hide a dependency. The format registry's ``"module:name"`` references
are how the registry loads its formats on use, and are checked apart: each names a module of the formats layer.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "leafusd"

#: Lowest first. A module may import its own layer and the layers below it.
LAYERS = [
    ("foundation", ["leafusd", "leafusd.errors", "leafusd.resources", "leafusd.choices", "leafusd.memory",
                    "leafusd.children", "leafusd.jit"]),
    ("file io", ["leafusd.files.jsonio", "leafusd.files.image", "leafusd.files.video",
                 "leafusd.exchange.usd_diagnostics",
                 "leafusd.files.gif", "leafusd.exchange.usdtext", "leafusd.files.confine"]),
    ("core", ["leafusd.physics", "leafusd.features", "leafusd.sprites", "leafusd.som", "leafusd.evaluate",
              "leafusd.parallel", "leafusd.renderscene"]),
    ("pipeline", ["leafusd.synth", "leafusd.synth_objects", "leafusd.extract", "leafusd.extraction",
                  "leafusd.extraction.background", "leafusd.extraction.camera", "leafusd.extraction.shadow",
                  "leafusd.extraction.segment", "leafusd.extraction.track", "leafusd.extraction.blur",
                  "leafusd.extraction.overlay", "leafusd.extraction.clip", "leafusd.extraction.command",
                  "leafusd.learn", "leafusd.scene"]),
    ("formats", ["leafusd.exchange", "leafusd.exchange.scenefile", "leafusd.exchange.layout",
                 "leafusd.exchange.usd_write", "leafusd.exchange.usd_read", "leafusd.exchange.usd_validate",
                 "leafusd.exchange.gltf_write", "leafusd.exchange.gltf_read", "leafusd.exchange.gltf_validate",
                 "leafusd.exchange.upm"]),
    ("drawing and writing", ["leafusd.compositor", "leafusd.export", "leafusd.plot", "leafusd.viewer"]),
    ("commands", ["leafusd.render", "leafusd.validate", "leafusd.demo", "leafusd.preview"]),
    ("cli", ["leafusd.cli"]),
]
LAYER = {module: n for n, (_, modules) in enumerate(LAYERS) for module in modules}
#: Third-party packages that only these modules may import: pxr stays in the USD modules.
ONLY = {"pxr": ("leafusd.exchange.usd_write", "leafusd.exchange.usd_read", "leafusd.exchange.usd_validate",
                "leafusd.exchange.usd_diagnostics")}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports(name: str, path: Path) -> set[str]:
    """Every module ``name`` imports, anywhere in its source, as absolute names (``from .x import y`` counts
    as ``pkg.x.y`` when that is a module, else as ``pkg.x``)."""
    known = modules()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            for alias in node.names:
                full = f"{base}.{alias.name}"
                found.add(full if full in known else base)
    return found


def test_every_module_has_a_layer():
    assert sorted(set(modules()) - set(LAYER)) == []


@pytest.mark.parametrize("name", sorted(modules()))
def test_no_module_imports_a_layer_above_its_own(name):
    path = modules()[name]
    above = sorted(m for m in imports(name, path) if m in LAYER and LAYER[m] > LAYER[name])
    assert above == [], f"{name} ({LAYERS[LAYER[name]][0]}) imports {above}"
    for root, allowed in ONLY.items():
        used = sorted(m for m in imports(name, path) if m == root or m.startswith(root + "."))
        assert not used or name in allowed, f"{name} imports {used}: only {allowed} may"


def test_the_format_layer_imports_no_renderer_and_no_command():
    for name, path in modules().items():
        if name.startswith("leafusd.exchange"):
            bad = imports(name, path) & {"leafusd.compositor", "leafusd.render", "leafusd.validate", "leafusd.cli",
                                         "leafusd.export", "leafusd.demo"}
            assert not bad, f"{name} imports {sorted(bad)}"


def test_the_registry_names_only_format_modules():
    from leafusd import exchange

    refs = [r for f in exchange.formats() for r in (f.writer, f.reader, f.validator) if isinstance(r, str)]
    assert refs
    for ref in refs:
        module, _, attr = ref.partition(":")
        assert LAYER.get(module) == LAYER["leafusd.exchange"], ref
        assert callable(getattr(__import__(module, fromlist=[attr]), attr)), ref


def test_the_layer_test_sees_lazy_imports(tmp_path):
    """The reader must see an import inside a function, or the test above could not fail."""
    path = PACKAGE / "render.py"
    assert "leafusd.files.gif" in imports("leafusd.render", path)  # imported inside write_frames
