"""The wheel carries what an installed leafusd needs without a source checkout: its schemas and its samples."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from leafusd.resources import resource_dir

ROOT = Path(__file__).resolve().parent.parent


def test_resources_are_found_in_a_checkout():
    assert (resource_dir("schemas") / "features.schema.json").is_file()
    assert (resource_dir("samples") / "scenes" / "autumn_street.toml").is_file()


@pytest.mark.slow
def test_the_wheel_holds_schemas_samples_and_the_validator_wrapper(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(ROOT), "-w", str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    names = set(zipfile.ZipFile(next(tmp_path.glob("leafusd-*.whl"))).namelist())
    schemas = {p.name for p in (ROOT / "schemas").glob("*.json")}
    assert {f"leafusd/schemas/{n}" for n in schemas} <= names
    for rel in ("scenes/autumn_street.toml", "scenes/cherry_blossom.toml", "backgrounds/autumn_forest.png",
                "sprites/maple_00.png", "sprites/maple_00_back.png", "patterns/maple.json", "README.md"):
        assert f"leafusd/samples/{rel}" in names, rel
    assert "leafusd/data/gltf_validate.cjs" in names
    for init in (ROOT / "leafusd").rglob("__init__.py"):  # every subpackage ships
        assert init.relative_to(ROOT).as_posix() in names, init
    from leafusd import viewer  # the viewer page, its script and the vendored three.js: it runs offline

    for rel in (viewer.PAGE, *viewer.ASSETS, "VENDOR.md"):
        assert f"leafusd/data/viewer/{rel}" in names, rel


def test_every_module_imports_where_there_is_no_fcntl():
    # Windows has no fcntl: with it made unimportable, every module of the package still imports (locks go
    # through filelock), and the locks an export and a writer take still work.
    code = (
        "import importlib, os, pkgutil, sys, tempfile\n"
        "sys.modules['fcntl'] = None\n"
        "import leafusd\n"
        "names = [m.name for m in pkgutil.walk_packages(leafusd.__path__, 'leafusd.')\n"
        "         if m.name != 'leafusd.cli.__main__']\n"
        "for name in names:\n"
        "    importlib.import_module(name)\n"
        "from leafusd.files import atomic\n"
        "with tempfile.TemporaryDirectory() as d:\n"
        "    atomic.atomic_write_bytes(d + '/x.json', b'{}')\n"
        "    assert atomic.remove_stale([d + '/x.json']) == []\n"
        "    assert sorted(os.listdir(d)) == ['x.json'], os.listdir(d)\n"
        "assert sys.modules['fcntl'] is None\n"
        "print(' '.join(names))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    listed = {p.relative_to(ROOT).with_suffix("").as_posix().replace("/", ".").removesuffix(".__init__")
              for p in (ROOT / "leafusd").rglob("*.py")}
    assert set(r.stdout.split()) == listed - {"leafusd", "leafusd.cli.__main__"}  # every module was imported


def test_every_library_the_package_imports_is_a_declared_dependency():
    import ast
    import re
    import tomllib
    from importlib.metadata import packages_distributions

    imported = set()
    for path in (ROOT / "leafusd").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                imported |= {a.name.partition(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.partition(".")[0])
    third_party = {m for m in imported - sys.stdlib_module_names if m != "leafusd"}
    declared = {re.match(r"[A-Za-z0-9_.-]+", d)[0].lower().replace("_", "-")
                for d in tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]}
    distributions = packages_distributions()
    undeclared = {m: distributions.get(m) for m in third_party
                  if not {d.lower().replace("_", "-") for d in distributions.get(m, [])} & declared}
    assert {"PIL", "cv2", "pxr", "filelock"} <= third_party and undeclared == {}
