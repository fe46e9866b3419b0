"""`leafusd export --package upm`: a Unity package whose manifest follows Unity's documented rules."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from leafusd import export
from leafusd.errors import InputError
from leafusd.exchange import scenefile, upm
from leafusd.files import jsonio, schema

from .conftest import run_cli

ROOT = Path(__file__).resolve().parent.parent
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"
SCENE = ROOT / "samples" / "scenes" / "autumn_street.toml"
#: Unity's package manifest rules (Manual: "Package manifest file"): reverse-domain names starting with
#: com.<company>, lowercase letters, digits, hyphens, underscores and periods only, at most 214 characters;
#: SemVer versions; "unity" as MAJOR.MINOR.
NAME = re.compile(r"^com\.[a-z0-9][a-z0-9_-]*(\.[a-z0-9][a-z0-9_-]*)+$")
SEMVER = re.compile(r"^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)(-[0-9A-Za-z.-]+)?$")


@pytest.fixture(scope="module")
def package(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("upm")
    r = run_cli("export", str(PATTERNS), "-o", str(out), "--scene", str(SCENE), "--leaves", "6", "--duration", "0.5",
                "--format", "glb,usdz", "--package", "upm")
    assert r.returncode == 0, r.stderr
    return out / "com.leafusd.autumn_street"


def test_manifest_follows_unitys_rules(package):
    doc = json.loads((package / "package.json").read_text())
    assert NAME.match(doc["name"]) and len(doc["name"]) <= 214 and doc["name"] == "com.leafusd.autumn_street"
    assert SEMVER.match(doc["version"])
    assert re.fullmatch(r"\d{4}\.\d+", doc["unity"])
    assert doc["displayName"] and len(doc["displayName"]) <= 50 and doc["description"]
    assert all(NAME.match(k) and SEMVER.match(v) for k, v in doc["dependencies"].items())
    assert upm.GLTFAST[0] in doc["dependencies"]  # the glTF importer that the README names
    schema.check_schema(doc, "upm-package.schema.json")


def test_layout_is_unitys(package):
    assert sorted(p.name for p in package.iterdir()) == ["CHANGELOG.md", "LICENSE.md", "README.md", "Runtime",
                                                         "package.json"]
    runtime = sorted(p.name for p in (package / "Runtime").iterdir())
    assert runtime == ["autumn_street.glb", "autumn_street.usdz"]
    assert (package / "Runtime" / "autumn_street.glb").read_bytes() == (
        package.parent / "autumn_street.glb").read_bytes()


@pytest.mark.parametrize("name, want", [("autumn_street", "com.leafusd.autumn_street"),
                                        ("Cherry Blossom!", "com.leafusd.cherry-blossom"),
                                        ("__", "com.leafusd.leaffall")])
def test_package_names_are_made_valid(name, want):
    assert upm.package_name(name) == want and NAME.match(want)


def test_schema_rejects_a_bad_manifest():
    doc = upm.manifest("x", leaves=1, frames=1, fps=30)
    doc["name"] = "Leafusd.X"
    with pytest.raises(InputError, match="name"):
        schema.check_schema(doc, "upm-package.schema.json", source="package.json")


def test_package_needs_the_glb_and_force(tmp_path, package):
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SCENE, leaves=3, duration=0.2)
    with pytest.raises(InputError, match="needs the .glb"):
        export.export(patterns, cfg, tmp_path, formats=["usdc"], package="upm")
    with pytest.raises(InputError, match="package must be one of upm"):
        export.export(patterns, cfg, tmp_path, formats=["glb"], package="unreal")
    r = run_cli("export", str(PATTERNS), "-o", str(package.parent), "--scene", str(SCENE), "--leaves", "6",
                "--duration", "0.5", "--format", "glb", "--package", "upm")
    assert r.returncode == 2 and "com.leafusd.autumn_street" in r.stderr and "--force" in r.stderr


@pytest.mark.parametrize("name", ["../evil", "a/b", ".hidden", "c:d"])
def test_export_names_cannot_leave_the_folder(tmp_path, name):
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path / "out"), "--leaves", "2", "--duration", "0.2",
                "--name", name, "--format", "usda")
    assert r.returncode == 2 and "--name" in r.stderr
    assert not any(tmp_path.rglob("*.usda"))


def test_package_text_names_only_what_it_holds(tmp_path):
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path), "--scene", str(SCENE), "--leaves", "3", "--duration",
                "0.2", "--format", "glb", "--package", "upm")
    assert r.returncode == 0, r.stderr
    root = tmp_path / "com.leafusd.autumn_street"
    assert ".usdz" not in json.loads((root / "package.json").read_text())["description"]
    assert ".usdz" not in (root / "README.md").read_text()
