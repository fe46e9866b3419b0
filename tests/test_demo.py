"""`leafusd demo` end to end, on a reduced size: every promised file exists and validates."""

from __future__ import annotations

import json

import pytest

from leafusd.files import jsonio

from .conftest import run_cli

pytestmark = pytest.mark.slow  # the whole pipeline


def test_demo_runs_the_whole_pipeline(tmp_path):
    out = tmp_path / "demo"
    r = run_cli("demo", "-o", str(out), "--clips", "3", "--leaves", "12", "--duration", "1", "--networks", "4",
                "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)["summary"]
    assert summary["valid"] and summary["leaves"] == 12 and summary["frames"] == 30
    assert [s["stage"] for s in summary["stages"]] == ["synth", "extract", "learn", "scene", "export", "render",
                                                       "validate"]
    assert all(s["seconds"] >= 0 for s in summary["stages"])
    for rel in ("footage/truth.json", "footage/capture.json", "features.json", "patterns.json", "preview.mp4",
                "preview.gif", *(f"export/autumn_street.{f}" for f in ("usda", "usdc", "usdz", "glb", "gltf", "bin"))):
        assert (out / rel).is_file() and (out / rel).stat().st_size > 0, rel
    assert len(list((out / "footage").glob("clip_*.mp4"))) == 3
    jsonio.read(out / "features.json", "leafusd.features")
    jsonio.read(out / "patterns.json", "leafusd.patterns")
    checks = {(c["check"], c["asset"]): c["status"] for c in summary["checks"]}
    assert checks[("usd-validation", "autumn_street.usdz")] == "pass"
    assert checks[("gltf-validator", "autumn_street.glb")] == "pass"
    assert checks[("formats-agree", "autumn_street.glb")] == "pass"
    r = run_cli("validate", str(out / "export"))
    assert r.returncode == 0, r.stdout


def test_demo_text_summary_names_every_stage_and_file(tmp_path):
    r = run_cli("demo", "-o", str(tmp_path), "--clips", "2", "--leaves", "4", "--duration", "0.5", "--networks",
                "2")
    assert r.returncode == 0, r.stderr
    for word in ("synth", "extract", "learn", "export", "render", "validate", "autumn_street.glb", "preview.mp4"):
        assert word in r.stdout
