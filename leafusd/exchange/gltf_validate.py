"""Validating glTF files with the Khronos glTF-Validator (Node.js and the npm package ``gltf-validator``)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from importlib import resources
from pathlib import Path

from ..errors import InputError
from . import Report

VALIDATOR_HINT = ("the Khronos glTF-Validator needs Node.js and the npm package gltf-validator: `npm install "
                  "gltf-validator` and set LEAFUSD_NODE_MODULES to the node_modules folder")


def node_modules() -> Path | None:
    """Where ``gltf-validator`` is installed: $LEAFUSD_NODE_MODULES, a source checkout's tests/interop, or npm's
    global root."""
    candidates = []
    if os.environ.get("LEAFUSD_NODE_MODULES"):
        candidates.append(Path(os.environ["LEAFUSD_NODE_MODULES"]))
    candidates.append(Path(__file__).resolve().parents[2] / "tests" / "interop" / "node_modules")
    if shutil.which("npm"):
        r = subprocess.run(["npm", "root", "-g"], capture_output=True, text=True)
        if r.returncode == 0 and r.stdout.strip():
            candidates.append(Path(r.stdout.strip()))
    return next((c for c in candidates if (c / "gltf-validator").is_dir()), None)


def gltf_reports(paths: list[Path]) -> list[dict]:
    """The Khronos validator's JSON report of each glTF file. Raises InputError when it cannot run."""
    modules = node_modules()
    if shutil.which("node") is None or modules is None:
        raise InputError(VALIDATOR_HINT)
    script = resources.files("leafusd") / "data" / "gltf_validate.cjs"
    r = subprocess.run(["node", str(script), *map(str, paths)], capture_output=True, text=True,
                       env={**os.environ, "NODE_PATH": str(modules)})
    if r.returncode != 0:
        raise InputError(f"the glTF-Validator failed: {r.stderr.strip()[-500:]}")
    return [json.loads(line) for line in r.stdout.splitlines()]


def _report(raw: dict) -> Report:
    if "error" in raw:  # the validator could not read this file at all
        return Report("fail", f"the validator cannot read it: {raw['error']}")
    issues = raw["issues"]
    bad = [f"{m['code']}: {m['message']} ({m.get('pointer', '')})" for m in issues["messages"] if m["severity"] <= 1]
    status = "fail" if issues["numErrors"] or issues["numWarnings"] else "pass"
    return Report(status, f"{issues['numErrors']} errors, {issues['numWarnings']} warnings", bad)


def reports(paths: list[Path]) -> list[Report]:
    """The registry's validator interface: one :class:`~leafusd.exchange.Report` per file, all from one run of
    the validator; each is a skip, saying why, when the validator cannot run here."""
    if not paths:
        return []
    try:
        raw = gltf_reports(paths)
    except InputError as e:
        return [Report("skip", str(e)) for _ in paths]
    return [_report(r) for r in raw]
