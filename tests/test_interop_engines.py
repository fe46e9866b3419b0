"""Game engines and importers on our glTF: Godot 3.2 (its editor imports the file, a GDScript samples it), assimp
(info, dump, export to assbin and glb2 and back), Babylon.js (NullEngine in Node) and gltf-transform (validate,
inspect). Each plays or reads the file itself; its transforms are held to the scene model at whole frames."""

from __future__ import annotations

import json
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from modelref import model_matrix

from leafusd import export
from leafusd.exchange import scenefile
from leafusd.exchange.layout import ALPHA_CUTOFF
from leafusd.files import jsonio

from . import engines

pytestmark = pytest.mark.interop  # Godot, assimp, Babylon.js and gltf-transform

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples"
PATTERNS = SAMPLES / "patterns" / "maple.json"
#: Whole output frames sampled in the small scenes (1 s at 30 fps).
FRAMES = [0, 1, 7, 13, 14, 22, 29]
#: What the engines must hold at those frames (issue 23): Godot 3.2 at 30 fps with the optimizer off.
GODOT = {"metres": 1e-4, "degrees": 0.05, "scale": 1e-3}
BABYLON = {"metres": 1e-5, "degrees": 0.01, "scale": 1e-5}


def _export(out: Path, scene: str, *, leaves: int, duration: float, formats=("glb", "gltf")):
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SAMPLES / "scenes" / f"{scene}.toml", leaves=leaves, duration=duration)
    summary = export.export(patterns, cfg, out, formats=list(formats), instancing="xform")
    return out, summary["tracks"]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The autumn street (sprite mode, perspective, a background plate): 6 leaves over 1 s."""
    return _export(tmp_path_factory.mktemp("engines") / "small", "autumn_street", leaves=6, duration=1.0)


@pytest.fixture(scope="module")
def tilt(tmp_path_factory):
    """The cherry blossom (tilt mode: the card turns over): 5 leaves over 1 s."""
    return _export(tmp_path_factory.mktemp("engines") / "tilt", "cherry_blossom", leaves=5, duration=1.0,
                   formats=("glb",))


@pytest.fixture(scope="module")
def big(tmp_path_factory):
    """1,000 leaves over 0.5 s: past Godot 3's 1,024 animated nodes if each leaf animated more than one node."""
    return _export(tmp_path_factory.mktemp("engines") / "big", "autumn_street", leaves=1000, duration=0.5,
                   formats=("glb",))


def read_glb_json(path: Path) -> dict:
    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20: 20 + length])


# ---------------------------------------------------------------------------------------------- comparisons
def decompose(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Translation (3,), rotation (3, 3) and scale (3,) of a T·R·S matrix (4, 4) with positive scales."""
    block = m[:3, :3]
    scale = np.linalg.norm(block, axis=0)
    return m[:3, 3], block / np.where(scale > 0, scale, 1.0), scale


def errors(got: np.ndarray, want: np.ndarray) -> dict:
    """Position (m), rotation (degrees; only where every scale is over 1e-2, since a card squashed to nothing has
    no orientation to speak of) and scale errors of one world matrix against another."""
    (tg, rg, sg), (tw, rw, sw) = decompose(got), decompose(want)
    out = {"metres": float(np.linalg.norm(tg - tw)), "scale": float(np.abs(sg - sw).max()), "degrees": 0.0}
    if sw.min() > 1e-2 and sg.min() > 1e-2:
        c = np.clip((np.trace(rg.T @ rw) - 1) / 2, -1.0, 1.0)
        out["degrees"] = float(np.degrees(np.arccos(c)))
    return out


def worst(tracks, nodes: dict, frames, *, ids=None) -> dict:
    """The largest errors over every leaf and frame of a loader's world matrices (``nodes[leaf]``: one row-major
    4x4 per frame) against the model; ``frozen`` counts leaves the model moves and the loader leaves still."""
    scale = tracks.exported_scale()
    out = {"metres": 0.0, "degrees": 0.0, "scale": 0.0, "frozen": 0, "missing": 0}
    for i, leaf in enumerate(tracks.ids if ids is None else ids):
        if leaf not in nodes:
            out["missing"] += 1
            continue
        got = np.array(nodes[leaf], dtype=np.float64).reshape(-1, 4, 4)
        want = np.array([model_matrix(tracks, i, f, scale) for f in frames])
        for g, w in zip(got, want, strict=True):
            for k, v in errors(g, w).items():
                out[k] = max(out[k], v)
        moves = np.abs(np.diff(want[:, :3, 3], axis=0)).max() > 1e-3
        if moves and np.abs(np.diff(got[:, :3, 3], axis=0)).max() < 1e-6:
            out["frozen"] += 1
    return out


def facing_camera(m: np.ndarray, camera) -> bool:
    """The card's front (its local +Z) faces the camera: what back-face culling shows. ``m`` (4, 4)."""
    return float(m[:3, 2] @ (np.asarray(camera, dtype=np.float64) - m[:3, 3])) > 0


def shown_sides(nodes: dict, leaf: str, k: int, camera) -> tuple[bool, bool]:
    """Which of a leaf's sides a loader shows at its k-th sample: a side node drawn at a nonzero scale facing the
    camera, or (one node per leaf, both sides in its mesh) the side its card turns to the camera."""
    m = np.array(nodes[leaf][k], dtype=np.float64).reshape(4, 4)
    if f"{leaf}_front" in nodes:
        out = []
        for side in ("front", "back"):
            s = np.array(nodes[f"{leaf}_{side}"][k], dtype=np.float64).reshape(4, 4)
            out.append(bool(np.linalg.norm(s[:3, :3], axis=0).min() > 1e-3 and facing_camera(s, camera)))
        return out[0], out[1]
    if np.linalg.norm(m[:3, :3], axis=0).min() <= 1e-3:
        return False, False
    front = facing_camera(m, camera)
    return front, not front


def model_sides(tracks, i: int, f: int) -> tuple[bool, bool]:
    """The sides the file shows of leaf i at frame f: none while hidden, else the one its card turns to the camera
    (in sprite mode the paper's side, except where a swap's turn and the view's slant together pass 90 degrees)."""
    if not tracks.visible[i, f]:
        return False, False
    front = facing_camera(model_matrix(tracks, i, f, tracks.exported_scale()), tracks.camera["position"])
    return front, not front


def wrong_sides(tracks, nodes: dict, frames) -> int:
    """Samples where a loader shows another side than the file."""
    wrong = 0
    for i, leaf in enumerate(tracks.ids):
        for k, f in enumerate(frames):
            wrong += shown_sides(nodes, leaf, k, tracks.camera["position"]) != model_sides(tracks, i, f)
    return wrong


def within(figures: dict, bounds: dict) -> bool:
    return all(figures[k] <= v for k, v in bounds.items()) and figures["frozen"] == 0 and figures["missing"] == 0


# ---------------------------------------------------------------------------------------------- Godot 3.2
@pytest.mark.parametrize("suffix", ["glb", "gltf"])
def test_godot_at_the_exports_fps_plays_the_leaves_as_the_file_does(small, tmp_path, suffix, record_property):
    folder, tracks = small
    run = engines.godot_sample(folder / f"autumn_street.{suffix}", np.array(FRAMES) / tracks.fps, tmp_path)
    figures = worst(tracks, run.nodes, FRAMES)
    record_property("godot_30fps", figures)
    assert engines.GODOT_LIMIT_MESSAGE not in run.log
    assert within(figures, GODOT), figures


def test_godot_at_its_defaults_freezes_nothing(small, tmp_path, record_property):
    """15 fps with the optimizer on: the error is reported, not judged; no leaf may stand still."""
    folder, tracks = small
    run = engines.godot_sample(folder / "autumn_street.glb", np.array(FRAMES) / tracks.fps, tmp_path, fps=None,
                               optimizer=None)
    figures = worst(tracks, run.nodes, FRAMES)
    record_property("godot_defaults", figures)
    print(f"Godot 3.2 at its import defaults (15 fps, optimizer on): {figures}")
    assert figures["frozen"] == 0 and figures["missing"] == 0


def test_godot_shows_the_files_side_at_every_frame(small, tmp_path, record_property):
    folder, tracks = small
    frames = list(range(tracks.frames))
    run = engines.godot_sample(folder / "autumn_street.glb", np.array(frames) / tracks.fps, tmp_path)
    wrong = wrong_sides(tracks, run.nodes, frames)
    record_property("godot_wrong_sides", wrong)
    assert wrong == 0, f"{wrong} of {len(tracks.ids) * len(frames)} samples show the other side"


def test_godot_moves_every_leaf_of_a_thousand(big, tmp_path, record_property):
    folder, tracks = big
    frames = [0, 5, 14]
    run = engines.godot_sample(folder / "autumn_street.glb", np.array(frames) / tracks.fps, tmp_path)
    figures = worst(tracks, run.nodes, frames)
    record_property("godot_1000_leaves", figures)
    assert engines.GODOT_LIMIT_MESSAGE not in run.log, "Godot 3's NODE_CACHE_UPDATE_MAX was reached"
    assert within(figures, GODOT), figures


@pytest.mark.xfail(strict=True, reason="Godot 3.2 imports a .glb's embedded textures with repeat on: its glTF importer "
                                       "has no samplers, so no file can ask for clamp")
def test_godot_reads_the_leaf_materials_as_written(small, tmp_path):
    folder, tracks = small
    run = engines.godot_sample(folder / "autumn_street.glb", [0.0], tmp_path)
    surfaces = [m for mats in run.materials.values() for m in mats if m["name"] != "background"]
    assert surfaces
    for m in surfaces:
        assert m["class"] == "SpatialMaterial" and m["alpha_scissor"] and not m["transparent"]
        assert m["alpha_scissor_threshold"] == pytest.approx(ALPHA_CUTOFF)
        assert m["albedo_texture"] is not None and not m["albedo_texture"]["repeat"]
        assert m["unshaded"] or (m["metallic"] == 0 and m["roughness"] == 1)


# ---------------------------------------------------------------------------------------------- Babylon.js
@pytest.mark.parametrize("suffix", ["glb", "gltf"])
def test_babylon_plays_the_leaves_as_the_file_does(small, suffix, record_property):
    folder, tracks = small
    data = engines.babylon_sample(folder / f"autumn_street.{suffix}", np.array(FRAMES) / tracks.fps)
    figures = worst(tracks, data["nodes"], FRAMES)
    record_property("babylon", figures)
    assert within(figures, BABYLON), figures
    assert wrong_sides(tracks, data["nodes"], FRAMES) == 0
    assert len(data["animations"]) == 1
    leaf_materials = [m for m in data["materials"].values() if m["name"] != "background"]
    assert leaf_materials and all(m["unlit"] and m["alphaCutOff"] == ALPHA_CUTOFF and m["backFaceCulling"]
                                  for m in leaf_materials)


def test_babylon_plays_a_card_that_turns_over(tilt):
    folder, tracks = tilt
    data = engines.babylon_sample(folder / "cherry_blossom.glb", np.array(FRAMES) / tracks.fps)
    assert within(worst(tracks, data["nodes"], FRAMES), BABYLON)


# ---------------------------------------------------------------------------------------------- gltf-transform
@pytest.mark.parametrize("suffix", ["glb", "gltf"])
def test_gltf_transform_validates_with_no_error_and_no_warning(small, suffix):
    folder, _ = small
    r = engines.gltf_transform("validate", folder / f"autumn_street.{suffix}")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "No errors found." in r.stdout and "No warnings found." in r.stdout, r.stdout


def test_gltf_transform_inspect_counts_the_files_animation(small):
    folder, tracks = small
    doc = read_glb_json(folder / "autumn_street.glb")
    r = engines.gltf_transform("inspect", folder / "autumn_street.glb")
    assert r.returncode == 0, r.stderr
    section = r.stdout.split("ANIMATIONS", 1)[1]
    row = re.search(r"│\s*0\s*│\s*autumn_street\s*│\s*(\d+)\s*│\s*(\d+)\s*│[^│]*│\s*(\d+)\s*│", section)
    assert row, section
    anim = doc["animations"][0]
    keys = sum(doc["accessors"][s["input"]]["count"] for s in anim["samplers"])
    assert tuple(map(int, row.groups())) == (len(anim["channels"]), len(anim["samplers"]), keys)


# ---------------------------------------------------------------------------------------------- assimp
def file_channels(doc: dict) -> dict:
    """Per animated node name, the key count of each path, as the file holds them."""
    out: dict = {}
    anim = doc["animations"][0]
    for ch in anim["channels"]:
        name = doc["nodes"][ch["target"]["node"]]["name"]
        count = doc["accessors"][anim["samplers"][ch["sampler"]]["input"]]["count"]
        out.setdefault(name, {})[ch["target"]["path"]] = count
    return out


def check_dump(dump: engines.AssimpDump, doc: dict) -> None:
    """assimp's channels: one per animated node, each path with the file's key count (a path the file does not
    animate has one key, the rest value), and only unit quaternions."""
    want = file_channels(doc)
    assert set(dump.channels) == set(want)
    for name, paths in want.items():
        got = dump.channels[name]
        for path, kind in (("translation", "position"), ("rotation", "rotation"), ("scale", "scaling")):
            assert len(got[kind]) == paths.get(path, 1), (name, path)
        np.testing.assert_allclose(np.linalg.norm(got["rotation"], axis=1), 1.0, atol=2e-6, err_msg=name)


def test_assimp_reads_every_channel_and_key(small, tmp_path):
    folder, tracks = small
    info = engines.assimp("info", str(folder / "autumn_street.glb"))
    assert info.returncode == 0, info.stderr
    doc = read_glb_json(folder / "autumn_street.glb")
    counts = dict(re.findall(r"^(Nodes|Animations|Animation Channels):\s+(\d+)", info.stdout, re.M))
    assert int(counts["Nodes"]) == len(doc["nodes"]) and int(counts["Animations"]) == 1
    assert int(counts["Animation Channels"]) == len(file_channels(doc))
    dump = engines.assimp_dump(folder / "autumn_street.glb", tmp_path / "d.assxml")
    assert set(tracks.ids) <= set(dump.nodes)
    for i, leaf in enumerate(tracks.ids):  # the leaf's own keys are the model's, to the dump's 6 decimals
        ch = dump.channels[leaf]
        np.testing.assert_allclose(ch["position"], tracks.position[i], atol=1.5e-6)
        np.testing.assert_allclose(ch["scaling"], tracks.exported_scale()[i], atol=1.5e-6)
        np.testing.assert_allclose(ch["position_times"] / dump.ticks_per_second, tracks.times, atol=1e-6)
    check_dump(dump, doc)


@pytest.mark.parametrize("fmt,suffix", [("assbin", "assbin"), ("glb2", "glb")])
def test_assimp_exports_and_reads_back_the_same_animation(small, tmp_path, fmt, suffix):
    folder, _ = small
    out = tmp_path / f"out.{suffix}"
    r = engines.assimp("export", str(folder / "autumn_street.glb"), str(out), "-f" + fmt)
    assert r.returncode == 0, r.stdout[-1500:] + r.stderr[-1500:]
    check_dump(engines.assimp_dump(out, tmp_path / "back.assxml"), read_glb_json(folder / "autumn_street.glb"))
