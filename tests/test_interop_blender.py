"""A real DCC: Blender (the bpy wheel, in its own venv) imports our USD and must see the scene model's motion.

Blender's axis conversion for a Y-up stage is C = Rx(+90°) on the root: world_blender = C · M (INTEROP.md, and
measured in tests/interop/README.md). Blender ignores USD ``visibility``, so sides and delays are checked as the
zero scales the exporter also writes.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from modelref import C, assert_close, model_matrix

from leafusd import export
from leafusd.exchange import scenefile
from leafusd.files import jsonio

pytestmark = pytest.mark.interop  # Blender, as a Python module in .venv-blender

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples"
FRAMES = [0.0, 7.5, 20.0, 33.25, 41.0]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("blender")
    patterns = jsonio.read(SAMPLES / "patterns" / "maple.json", "leafusd.patterns")
    cfg = scenefile.load_scene(SAMPLES / "scenes" / "autumn_street.toml", leaves=8, duration=1.5)
    xform = export.export(patterns, cfg, out / "xform", formats=["usda", "usdc", "glb", "gltf"], instancing="xform")
    inst = export.export(patterns, cfg, out / "inst", formats=["usdc"], instancing="pointinstancer")
    return out, xform["tracks"], inst["tracks"]


def dump(blender: Path, path: Path, out: Path, *args: str) -> dict:
    r = subprocess.run([str(blender), str(ROOT / "tests" / "interop" / "blender_dump.py"), "--file", str(path),
                        "--frames", ",".join(f"{f:g}" for f in FRAMES), "--out", str(out), *args],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads(out.read_text())


@pytest.mark.parametrize("suffix", ["usda", "usdc"])
def test_blender_sees_the_scene_models_leaves(blender, exported, tmp_path, suffix):
    out, tracks, _ = exported
    names = tracks.ids[:5]
    data = dump(blender, out / "xform" / f"autumn_street.{suffix}", tmp_path / "d.json", "--names", ",".join(names))
    assert data["frame_range"] == [0, tracks.frames - 1]
    scale = tracks.exported_scale()
    checked = 0
    for i, leaf in enumerate(names):
        obj = data["objects"][leaf]
        for f in FRAMES:
            got = np.array(obj["frames"][f"{f:g}"]["matrix_world"])
            want = C @ model_matrix(tracks, i, f, scale, steps=True)
            assert_close(got, want, metres=1e-5, radians=1e-4)
            checked += 1
        # sides: both cards, back to back, carry the leaf's own transform; its turn shows one to the camera
        for f in FRAMES:
            leaf_scale = np.array(obj["frames"][f"{f:g}"]["world_scale"])
            for side in ("front", "back"):
                card = np.array(data["objects"][f"{leaf}_{side}"]["frames"][f"{f:g}"]["world_scale"])
                np.testing.assert_allclose(card, leaf_scale, atol=1e-6)
    assert checked == len(names) * len(FRAMES)


@pytest.mark.parametrize("suffix", ["glb", "gltf"])
def test_blender_plays_the_gltf(blender, exported, tmp_path, suffix):
    """glTF in Blender: world = C·M·C⁻¹. Blender turns rotation keys into quaternion f-curves and interpolates
    them component by component (nlerp), so between frames it is held to the nlerp of the model's keys; at
    frames, to the model itself."""
    out, tracks, _ = exported
    names = tracks.ids[:5]
    data = dump(blender, out / "xform" / f"autumn_street.{suffix}", tmp_path / "g.json", "--names", ",".join(names))
    scale = tracks.exported_scale()
    for i, leaf in enumerate(names):
        for f in FRAMES:
            got = np.array(data["objects"][leaf]["frames"][f"{f:g}"]["matrix_world"])
            want = C @ model_matrix(tracks, i, f, scale, rotation="nlerp") @ C.T
            assert_close(got, want, metres=1e-5, radians=1e-4)
            if float(f).is_integer():
                assert_close(got, C @ model_matrix(tracks, i, f, scale) @ C.T, metres=1e-5, radians=1e-4)
            # one object per leaf, both sides in its mesh: its matrix (above) carries the turn that shows a side
            assert f"{leaf}_front" not in data["objects"]


def test_blender_sees_the_pointinstancer(blender, exported, tmp_path):
    out, _, tracks = exported
    data = dump(blender, out / "inst" / "autumn_street.usdc", tmp_path / "i.json", "--instances")
    for f in (0.0, 20.0, 41.0):
        # each point instances its prototype: the species' Xform (an empty) and its two card meshes
        rows = [r for r in data["instances"][f"{f:g}"] if r["data"] is not None]
        shown = np.flatnonzero(tracks.visible[:, int(f)])
        # invisibleIds are not drawn; each point draws its prototype's two cards, back to back
        assert sorted(r["point_index"] for r in rows) == sorted(2 * shown.tolist())
        for r in rows:
            i = r["point_index"]
            want = C @ model_matrix(tracks, i, f, tracks.scale)
            # PointInstancer orientations are half precision (quath): about 2e-3 rad
            assert_close(np.array(r["matrix_world"]), want, metres=1e-5, radians=2.5e-3)
        assert sorted(r["name"].rsplit("_", 1)[1] for r in rows) == ["back"] * len(shown) + ["front"] * len(shown)


def test_dump_refuses_a_missing_leaf(blender, exported, tmp_path):
    out, _, _ = exported
    r = subprocess.run([str(blender), str(ROOT / "tests" / "interop" / "blender_dump.py"), "--file",
                        str(out / "xform" / "autumn_street.usdc"), "--frames", "0", "--names", "leaf_9999",
                        "--out", str(tmp_path / "x.json")], capture_output=True, text=True)
    assert r.returncode == 3 and "leaf_9999" in r.stderr + r.stdout


def test_this_python_is_not_blenders():
    assert "venv-blender" not in sys.executable  # the main suite runs in the project's venv


@pytest.mark.parametrize(("mode", "layer_mode"), [("sprite", "perspective"), ("tilt", "perspective"),
                                                  ("sprite", "flat")])
def test_cycles_silhouette_matches_the_compositor(blender, tmp_path, mode, layer_mode):
    """Blender's Cycles (CPU) renders one frame of the .glb through its camera; the cut-out silhouette of the cards
    must agree with the compositor's (IoU at least 0.95). The plate is left out so that only cards cover pixels.
    Both modes use the maple leaves: the petals of the cherry scene are 3 px at this size, too small for an IoU
    to measure anything but sampling."""
    scene, frame = "autumn_street", 80
    from leafusd import render
    from leafusd.compositor import Compositor
    from leafusd.files import image

    patterns = jsonio.read(SAMPLES / "patterns" / "maple.json", "leafusd.patterns")
    cfg = scenefile.load_scene(SAMPLES / "scenes" / f"{scene}.toml", leaves=200, duration=3.0)
    cfg.background, cfg.mode, cfg.layer_mode = None, mode, layer_mode
    export.export(patterns, cfg, tmp_path, formats=["glb"])
    glb = tmp_path / f"{scene}.glb"
    r = subprocess.run([str(blender), str(ROOT / "tests" / "interop" / "blender_silhouette.py"), str(glb),
                        str(tmp_path / "cycles.png"), "--frame", str(frame), "--size", "960x540"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    cycles = image.read_rgba(tmp_path / "cycles.png")[..., 3] > 127
    ours = Compositor(render.read_scene(glb), (960, 540)).render(frame, coverage=True)
    assert ours.sum() > 2000  # enough cards in view for the comparison to mean something
    iou = (cycles & ours).sum() / (cycles | ours).sum()
    assert iou >= 0.95, iou
