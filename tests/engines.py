"""Running the engines and importers of tests/interop on an exported file: Godot 3.2 (headless editor build),
assimp, Babylon.js (NullEngine in Node) and gltf-transform. Each function runs the real program and returns what
it read, parsed; /work/shared/INTEROP.md says how each runs headless here."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

INTEROP = Path(__file__).resolve().parent / "interop"
#: Godot 3's AnimationPlayer applies at most this many animated nodes a step (NODE_CACHE_UPDATE_MAX).
GODOT_NODE_LIMIT = 1024
GODOT_LIMIT_MESSAGE = "cache_update_size >= NODE_CACHE_UPDATE_MAX"
_ENV = {**os.environ, "LANG": "en_US.UTF-8"}  # Godot prints an error under the C locale


def need(program: str) -> str:
    """The path of ``program``, or a failure that says how to install it."""
    found = shutil.which(program)
    if found is None:
        raise AssertionError(f"{program} is missing: run `make test` (tests/interop/setup_engines.sh installs it)")
    return found


def node_module(name: str) -> Path:
    path = INTEROP / "node_modules" / name
    if shutil.which("node") is None or not path.is_dir():
        raise AssertionError(f"Node and {path} are needed: run `make test` (tests/interop/setup_engines.sh)")
    return path


# ---------------------------------------------------------------------------------------------- Godot
@dataclass
class GodotRun:
    nodes: dict  # name -> list of 16 floats (row-major, column vectors) per time
    materials: dict  # MeshInstance name -> one dict per surface
    animations: list
    log: str  # what the import and the sampling printed, without the harmless free_static lines

    def matrices(self, name: str) -> np.ndarray:
        return np.array(self.nodes[name], dtype=np.float64).reshape(-1, 4, 4)


def godot_sample(path: Path, times, work: Path, *, fps: float | None = 30, optimizer: bool | None = False,
                 prefix: str = "leaf_") -> GodotRun:
    """Import ``path`` (.glb or .gltf with what it names beside it) into a fresh Godot project in ``work`` with
    the given import options (None: Godot's default), then sample every Spatial named ``prefix...`` at ``times``."""
    exe = need("godot3-server")
    project = work / "project"
    if project.exists():
        shutil.rmtree(project)
    project.mkdir(parents=True)
    (project / "project.godot").write_text('config_version=4\n\n[application]\n\nconfig/name="leafusd-interop"\n')
    for item in path.parent.iterdir():  # the file and what it names (.bin, textures/)
        if item.suffix in (".bin", path.suffix) and item.stem == path.stem or item.name == "textures":
            (shutil.copytree if item.is_dir() else shutil.copy)(item, project / item.name)
    params = []
    if fps is not None:
        params.append(f"animation/fps={fps:g}")
    if optimizer is not None:
        params.append(f"animation/optimizer/enabled={'true' if optimizer else 'false'}")
    (project / f"{path.name}.import").write_text(
        f'[remap]\n\nimporter="scene"\n\n[deps]\n\nsource_file="res://{path.name}"\n\n[params]\n\n'
        + "\n".join(params) + "\n")
    # the editor imports, then stops with "Invalid export preset name" and exit 1: that is expected
    imp = subprocess.run([exe, "--path", str(project), "--export-pack", "__import_only__", "x.pck"],
                         capture_output=True, text=True, env=_ENV, timeout=900)
    if "Invalid export preset name" not in imp.stdout + imp.stderr:
        raise AssertionError(f"Godot did not finish importing {path}: {imp.stdout[-2000:]}{imp.stderr[-2000:]}")
    shutil.copy(INTEROP / "godot" / "sample.gd", project / "sample.gd")
    out = work / "godot.json"
    (project / "request.json").write_text(json.dumps({"file": path.name, "times": [float(t) for t in times],
                                                      "out": str(out), "prefix": prefix}))
    run = subprocess.run([exe, "--path", str(project), "-s", "sample.gd"], capture_output=True, text=True,
                         env=_ENV, timeout=900)
    if run.returncode != 0 or not out.exists():
        raise AssertionError(f"sample.gd failed on {path} (exit {run.returncode}): {run.stderr[-2000:]}")
    data = json.loads(out.read_text())
    log = "\n".join(line for line in (imp.stdout + imp.stderr + run.stdout + run.stderr).splitlines()
                    if "free_static" not in line)
    return GodotRun(nodes=data["nodes"], materials=data["materials"], animations=data["animations"], log=log)


# ---------------------------------------------------------------------------------------------- Babylon.js
def babylon_sample(path: Path, times, *, prefix: str = "leaf_") -> dict:
    """tests/interop/babylon_sample.mjs on ``path``: world matrices (row-major) per node and time, materials,
    animation groups."""
    node_module("@babylonjs/core")
    r = subprocess.run(["node", str(INTEROP / "babylon_sample.mjs"), str(path), prefix,
                        *(repr(float(t)) for t in times)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    data = json.loads(r.stdout)
    data["log"] = r.stderr
    return data


# ---------------------------------------------------------------------------------------------- gltf-transform
def gltf_transform(command: str, path: Path) -> subprocess.CompletedProcess:
    """``gltf-transform COMMAND FILE`` from the pinned @gltf-transform/cli."""
    cli = node_module("@gltf-transform/cli") / "bin" / "cli.js"
    return subprocess.run(["node", str(cli), command, str(path)], capture_output=True, text=True, timeout=900,
                          env={**os.environ, "NO_COLOR": "1", "FORCE_COLOR": "0"})


# ---------------------------------------------------------------------------------------------- assimp
@dataclass
class AssimpDump:
    nodes: list[str]
    ticks_per_second: float
    channels: dict  # node name -> {"position": (K, 3), "rotation": (K, 4) w x y z, "scaling": (K, 3), "*_times"}
    materials: list[dict]  # each material's properties, key -> text


def assimp(*args: str, timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run([need("assimp"), *args], capture_output=True, text=True, timeout=timeout)


def assimp_dump(path: Path, out: Path) -> AssimpDump:
    """``assimp dump`` of ``path`` as XML (values to 6 decimals), parsed."""
    r = assimp("dump", str(path), str(out))
    assert r.returncode == 0, f"assimp dump {path}: exit {r.returncode}: {r.stdout[-1500:]}{r.stderr[-1500:]}"
    root = ET.parse(out).getroot()
    nodes = [n.get("name") for n in root.iter("Node")]
    channels, tps = {}, 0.0
    for anim in root.iter("Animation"):
        tps = float(anim.get("tick_cnt"))
        for na in anim.iter("NodeAnim"):
            entry = {}
            for kind, tag in (("position", "PositionKey"), ("rotation", "RotationKey"), ("scaling", "ScalingKey")):
                keys = list(na.iter(tag))
                entry[f"{kind}_times"] = np.array([float(k.get("time")) for k in keys])
                values = [[float(v) for v in (k.text or "").split()] for k in keys]
                entry[kind] = np.array(values).reshape(len(keys), -1)
            channels[na.get("node")] = entry
        break  # the first animation
    materials = []
    for mat in root.iter("Material"):
        materials.append({p.get("key") + (f"/{p.get('tex_usage')}" if p.get("tex_usage") != "n/a" else ""):
                          re.sub(r"\s+", " ", (p.text or "").strip()) for p in mat.iter("MatProperty")})
    return AssimpDump(nodes=nodes, ticks_per_second=tps, channels=channels, materials=materials)
