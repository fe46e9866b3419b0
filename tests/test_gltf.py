"""glTF export: the Khronos validator, three independent loaders (tinygltf, three.js, trimesh for the scene
graph) and the USD stage must all agree with the scene model."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from modelref import assert_close, model_matrix

from leafusd import export
from leafusd.errors import InputError
from leafusd.exchange import gltf_validate, gltf_write, scenefile, usd_read
from leafusd.exchange.layout import ALPHA_CUTOFF, ExportLayout
from leafusd.files import jsonio

from .conftest import run_cli, sample_tinygltf

ROOT = Path(__file__).resolve().parent.parent
INTEROP = ROOT / "tests" / "interop"
SAMPLES = ROOT / "samples"
PATTERNS = SAMPLES / "patterns" / "maple.json"
FRAMES = [0.0, 7.5, 20.0, 33.25, 41.0]
SCENES = ["autumn_street", "cherry_blossom", "autumn_street_flat"]


def node_env() -> Path:
    if shutil.which("node") is None or not (INTEROP / "node_modules" / "gltf-validator").is_dir():
        pytest.fail("Node and tests/interop/node_modules are needed: run `make test` (it runs "
                    "tests/interop/setup_engines.sh)")
    return INTEROP


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """The autumn street (sprite mode, 5 layers, background), the cherry blossom (tilt mode, wind), and the autumn
    street with flat layers (an orthographic camera)."""
    out = tmp_path_factory.mktemp("gltf")
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    made = {}
    for scene, leaves in (("autumn_street", 12), ("cherry_blossom", 10)):
        cfg = scenefile.load_scene(SAMPLES / "scenes" / f"{scene}.toml", leaves=leaves, duration=1.5)
        summary = export.export(patterns, cfg, out / scene, formats=["glb", "gltf", "usdc"], instancing="xform")
        made[scene] = (out / scene, summary["tracks"])
    cfg = scenefile.load_scene(SAMPLES / "scenes" / "autumn_street.toml", leaves=12, duration=1.5)
    cfg.layer_mode = "flat"
    summary = export.export(patterns, cfg, out / "flat", formats=["glb", "gltf", "usdc"], instancing="xform",
                            name="autumn_street_flat")
    made["autumn_street_flat"] = (out / "flat", summary["tracks"])
    return made


def validate(paths: list[Path]) -> list[dict]:
    """The Khronos validator's reports, through the wrapper that `leafusd validate` runs."""
    node_env()
    return gltf_validate.gltf_reports(paths)


def read_glb(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    jlen, jtype = struct.unpack_from("<I4s", data, 12)
    assert jtype == b"JSON"
    blen, btype = struct.unpack_from("<I4s", data, 20 + jlen)
    assert btype == b"BIN\0"
    return json.loads(data[20: 20 + jlen]), data[28 + jlen: 28 + jlen + blen]


def faces_camera(tracks, world: np.ndarray) -> bool:
    """The card's front (local +Z, the front primitive's side) faces the camera: what back-face culling shows."""
    return float(world[:3, 2] @ (np.asarray(tracks.camera["position"]) - world[:3, 3])) > 0


# ---------------------------------------------------------------------------------------------- the validator
@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.interop
def test_khronos_validator_finds_no_error_and_no_warning(scenes, scene):
    folder, _ = scenes[scene]
    reports = validate([folder / f"{scene}.glb", folder / f"{scene}.gltf"])
    for report in reports:
        issues = report["issues"]
        problems = [m for m in issues["messages"] if m["severity"] <= 1]
        assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, problems
        assert report["info"]["animationCount"] == 1
        assert "KHR_materials_unlit" in report["info"]["extensionsUsed"]


@pytest.mark.interop
def test_validator_does_catch_a_broken_asset(scenes, tmp_path):
    """The wrapper reports what the validator finds: a min/max that lies about the data is an error."""
    folder, _ = scenes["autumn_street"]
    doc = json.loads((folder / "autumn_street.gltf").read_text())
    shutil.copy(folder / "autumn_street.bin", tmp_path / "autumn_street.bin")
    shutil.copytree(folder / "textures", tmp_path / "textures")
    doc["accessors"][1]["max"][0] += 1.0  # the first card's POSITION
    (tmp_path / "autumn_street.gltf").write_text(json.dumps(doc))
    report = validate([tmp_path / "autumn_street.gltf"])[0]
    assert report["issues"]["numErrors"] >= 1
    assert "ACCESSOR_MAX_MISMATCH" in {m["code"] for m in report["issues"]["messages"]}


# ---------------------------------------------------------------------------------------------- the asset itself
@pytest.mark.slow
def test_layout_names_metadata_and_materials(scenes):
    folder, tracks = scenes["autumn_street"]
    doc, blob = read_glb(folder / "autumn_street.glb")
    names = [n.get("name") for n in doc["nodes"]]
    assert names[:5] == ["World", "Camera", "Background", "plate", "Leaves"]
    leaves = doc["nodes"][names.index("Leaves")]["children"]
    assert [doc["nodes"][k]["name"] for k in leaves] == tracks.ids
    species = [m["name"] for m in doc["meshes"]]
    records = doc["scenes"][0]["extras"]["leafusd"].pop("leaves")
    for i, k in enumerate(leaves):
        node = doc["nodes"][k]
        meta = node["extras"]  # flat scalars: importers copy them, and assimp aborts on nested ones
        assert meta == {"layer": int(tracks.layer[i]), "depthCoefficient": pytest.approx(tracks.coefficient[i]),
                        "species": species[node["mesh"]], "appearFrame": int(tracks.appear[i])}
        assert records[i] == {"id": tracks.ids[i], **meta, "patterns": tracks.patterns[i]}
        assert "children" not in node  # one node per leaf: the mesh holds both sides
        mesh = doc["meshes"][node["mesh"]]
        assert [doc["materials"][p["material"]]["name"] for p in mesh["primitives"]] == [
            f"{mesh['name']}_front", f"{mesh['name']}_back"]
    channels = doc["animations"][0]["channels"]
    assert len(channels) == 3 * len(leaves) and {c["target"]["node"] for c in channels} == set(leaves)
    assert all(s.get("interpolation", "LINEAR") == "LINEAR" for s in doc["animations"][0]["samplers"])
    extras = doc["scenes"][0]["extras"]["leafusd"]
    assert extras == {"name": "autumn_street", "mode": "sprite", "fps": 30.0, "frames": tracks.frames,
                      "background": "textures/background.png"}
    for m in doc["materials"]:
        assert "KHR_materials_unlit" in m["extensions"] and m.get("doubleSided", False) is False
        if m["name"] == "background":
            assert m.get("alphaMode", "OPAQUE") == "OPAQUE"
        else:
            assert m["alphaMode"] == "MASK" and m["alphaCutoff"] == ALPHA_CUTOFF
    cam = doc["cameras"][0]["perspective"]
    assert cam["yfov"] == pytest.approx(np.radians(tracks.camera["fov"]))
    assert cam["aspectRatio"] == pytest.approx(tracks.camera["aspect"])
    # embedded textures are the PNGs beside the stage, byte for byte
    for image in doc["images"]:
        view = doc["bufferViews"][image["bufferView"]]
        data = blob[view["byteOffset"]: view["byteOffset"] + view["byteLength"]]
        assert image["mimeType"] == "image/png"
        assert data == (folder / "textures" / f"{image['name']}.png").read_bytes()


@pytest.mark.slow
def test_accessors_bounds_alignment_and_unit_quaternions(scenes):
    folder, _ = scenes["cherry_blossom"]
    doc, blob = read_glb(folder / "cherry_blossom.glb")
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
    bounded = 0
    for acc in doc["accessors"]:
        view = doc["bufferViews"][acc["bufferView"]]
        start = view["byteOffset"] + acc.get("byteOffset", 0)
        assert view["byteOffset"] % 4 == 0 and start % 4 == 0
        n = width[acc["type"]]
        dtype = np.float32 if acc["componentType"] == 5126 else np.uint16
        stride = view.get("byteStride", n * np.dtype(dtype).itemsize)
        rows = np.stack([np.frombuffer(blob, dtype, n, start + r * stride) for r in range(acc["count"])])
        if "min" in acc:
            bounded += 1
            assert acc["min"] == rows.min(axis=0).tolist() and acc["max"] == rows.max(axis=0).tolist()
    assert bounded >= 1 + len(doc["meshes"])  # every POSITION and every animation input
    for channel in doc["animations"][0]["channels"]:
        if channel["target"]["path"] == "rotation":
            acc = doc["accessors"][doc["animations"][0]["samplers"][channel["sampler"]]["output"]]
            start = doc["bufferViews"][acc["bufferView"]]["byteOffset"] + acc["byteOffset"]
            q = np.frombuffer(blob, np.float32, 4 * acc["count"], start).reshape(-1, 4)
            np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
            assert (np.einsum("ij,ij->i", q[1:], q[:-1]) >= 0).all()  # each in the hemisphere of the last


@pytest.mark.slow
def test_gltf_names_its_bin_and_textures_by_relative_uri(scenes, tmp_path):
    folder, _ = scenes["autumn_street"]
    doc = json.loads((folder / "autumn_street.gltf").read_text())
    assert doc["buffers"] == [{"byteLength": (folder / "autumn_street.bin").stat().st_size,
                               "uri": "autumn_street.bin"}]
    assert {im["uri"] for im in doc["images"]} <= {f"textures/{p.name}" for p in (folder / "textures").iterdir()}
    moved = tmp_path / "moved"
    shutil.copytree(folder, moved)  # the folder moves as a whole
    assert validate([moved / "autumn_street.gltf"])[0]["issues"]["numErrors"] == 0


@pytest.mark.slow
def test_same_scene_and_seed_give_identical_bytes(tmp_path):
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SAMPLES / "scenes" / "cherry_blossom.toml", leaves=5, duration=0.5)
    for run in ("a", "b"):
        export.export(patterns, cfg, tmp_path / run, formats=["glb", "gltf"])
    for name in ("cherry_blossom.glb", "cherry_blossom.gltf", "cherry_blossom.bin"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


@pytest.mark.slow
def test_trimesh_reads_the_scene_graph(scenes):
    trimesh = pytest.importorskip("trimesh")
    folder, tracks = scenes["autumn_street"]
    scene = trimesh.load(folder / "autumn_street.glb", force="scene")
    nodes = set(scene.graph.nodes)
    assert set(tracks.ids) <= nodes
    doc, _ = read_glb(folder / "autumn_street.glb")
    assert len(scene.geometry) == sum(len(m["primitives"]) for m in doc["meshes"])
    assert all(g.vertices.shape == (4, 3) and len(g.faces) == 2 for g in scene.geometry.values())


# ---------------------------------------------------------------------------------------------- the loaders
def check_loader(tracks, nodes: dict, times: list[float]) -> int:
    """Every leaf's world matrix against the model, and the side it turns to the camera at whole frames."""
    scale = tracks.exported_scale()
    checked = 0
    for i, leaf in enumerate(tracks.ids):
        for k, t in enumerate(times):
            frame = round(t * tracks.fps, 9)
            got = np.array(nodes[leaf][k]).reshape(4, 4)
            want = model_matrix(tracks, i, frame, scale)
            assert_close(got, want, metres=1e-5, radians=1e-4)
            if frame.is_integer() and scale[i, int(frame)].any():
                assert faces_camera(tracks, got) == faces_camera(tracks, want)
            checked += 1
    return checked


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("suffix", ["glb", "gltf"])
@pytest.mark.interop
def test_tinygltf_agrees_with_the_model(scenes, tinygltf, scene, suffix):
    folder, tracks = scenes[scene]
    times = [f / tracks.fps for f in FRAMES]
    data = sample_tinygltf(tinygltf, folder / f"{scene}.{suffix}", times)
    assert check_loader(tracks, data["nodes"], times) == len(tracks.ids) * len(times)
    assert data["meshes"]["plate" if scene == "autumn_street" else tracks.ids[0]]


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.interop
def test_threejs_agrees_with_the_model(scenes, scene):
    folder, tracks = scenes[scene]
    times = [f / tracks.fps for f in FRAMES]
    r = subprocess.run(["node", str(node_env() / "three_dump.mjs"), str(folder / f"{scene}.glb"),
                        *(repr(t) for t in times)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert check_loader(tracks, data["nodes"], times) == len(tracks.ids) * len(times)
    assert data["animations"][0]["tracks"] >= 3 * len(tracks.ids)
    front = next(m for m in data["materials"].values() if m["name"].endswith("_front"))
    assert front["alphaTest"] == ALPHA_CUTOFF and front["map"]["png"] and front["type"] == "MeshBasicMaterial"
    camera = data["cameras"][0]
    if tracks.layer_mode == "flat":  # an orthographic camera framing the nearest layer's frame
        half = tracks.camera["half_height"]
        assert camera["type"] == "OrthographicCamera"
        assert (camera["top"], camera["bottom"]) == (pytest.approx(half, rel=1e-6), pytest.approx(-half, rel=1e-6))
        assert camera["right"] == pytest.approx(half * tracks.camera["aspect"], rel=1e-6)
    else:
        assert camera["type"] == "PerspectiveCamera"
        assert camera["fov"] == pytest.approx(tracks.camera["fov"], abs=1e-4)


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.interop
def test_usd_and_gltf_are_one_scene(scenes, tinygltf, scene):
    """Every leaf at every frame: the .usdc read with pxr equals the .glb read with tinygltf."""
    folder, tracks = scenes[scene]
    frames = np.arange(tracks.frames, dtype=float)
    from_usd = usd_read.read_leaf_transforms(folder / f"{scene}.usdc", tracks.ids, frames)  # row vectors
    data = sample_tinygltf(tinygltf, folder / f"{scene}.glb", frames / tracks.fps)
    from_gltf = np.array([data["nodes"][leaf] for leaf in tracks.ids]).reshape(len(tracks.ids), len(frames), 4, 4)
    np.testing.assert_allclose(np.swapaxes(from_usd, -1, -2), from_gltf, atol=1e-5)


# ---------------------------------------------------------------------------------------------- bad input
@pytest.mark.slow
def test_zero_leaves_is_refused(tmp_path):
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SAMPLES / "scenes" / "autumn_street.toml", leaves=2, duration=0.2)
    summary = export.export(patterns, cfg, tmp_path / "ok", formats=["usda"])
    tracks = summary["tracks"]
    empty = type(tracks)(**{**tracks.__dict__, "ids": []})
    with pytest.raises(InputError, match="no leaves"):
        gltf_write.build(ExportLayout(tracks=empty, name="x", folder=tmp_path, species=("a",),
                                      textures=(("a.png", "b.png"),), background=None))


@pytest.mark.slow
def test_a_missing_texture_names_the_file_and_leaves_nothing(tmp_path):
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SAMPLES / "scenes" / "autumn_street.toml", leaves=2, duration=0.2)
    tracks = export.export(patterns, cfg, tmp_path / "ok", formats=["usda"])["tracks"]
    with pytest.raises(InputError, match="gone.png"):
        gltf_write.write_gltf(tmp_path / "x.glb", ExportLayout(
            tracks=tracks, name="x", folder=tmp_path, species=("a", "b", "c"),
            textures=(("gone.png", "gone.png"),) * 3, background=None))
    assert list(tmp_path.glob("x*")) == [] and list(tmp_path.glob(".x*")) == []


@pytest.mark.slow
def test_a_wrong_suffix_is_refused(tmp_path, scenes):
    _, tracks = scenes["autumn_street"]
    with pytest.raises(InputError, match="must end in .glb or .gltf"):
        gltf_write.write_gltf(tmp_path / "x.obj", ExportLayout(tracks=tracks, name="x", folder=tmp_path, species=(),
                                                               textures=(), background=None))


@pytest.mark.slow
def test_cli_exports_gltf_and_refuses_an_unknown_format(tmp_path):
    small = ("--scene", str(SAMPLES / "scenes" / "cherry_blossom.toml"), "--leaves", "4", "--duration", "0.5")
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path), *small, "--format", "glb,gltf")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cherry_blossom.bin", "cherry_blossom.glb",
                                                          "cherry_blossom.gltf", "textures"]
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path / "x"), "--format", "glb,fbx")
    assert r.returncode == 2 and "fbx" in r.stderr and "glb" in r.stderr and "Traceback" not in r.stderr
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path), *small, "--format", "gltf")
    assert r.returncode == 2 and "--force" in r.stderr and "cherry_blossom.bin" in r.stderr


# ---------------------------------------------------------------------------------------------- engine limits
def test_a_split_export_writes_parts_that_share_the_leaves_out(tmp_path):
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SAMPLES / "scenes" / "cherry_blossom.toml", leaves=7, duration=0.3)
    summary = export.export(patterns, cfg, tmp_path, formats=["glb"], split=3)
    tracks = summary["tracks"]
    assert summary["warnings"] == []
    seen = []
    for k in (1, 2, 3):
        doc, _ = read_glb(tmp_path / f"cherry_blossom_part{k}.glb")
        leaves = [n["name"] for n in doc["nodes"] if n.get("name", "").startswith("leaf_")]
        assert len(doc["animations"]) == 1 and len(doc["animations"][0]["channels"]) == 3 * len(leaves)
        assert [r["id"] for r in doc["scenes"][0]["extras"]["leafusd"]["leaves"]] == leaves
        seen += leaves
    assert seen == tracks.ids  # every leaf once, in order, in runs of 3, 2 and 2
    with pytest.raises(InputError, match="split: 1 parts"):
        export.export(patterns, cfg, tmp_path / "x", formats=["glb"], split=1)


def test_an_animation_past_godot_3s_node_limit_is_warned_of():
    assert gltf_write.engine_warnings(gltf_write.ENGINE_NODE_LIMIT) == []
    (warning,) = gltf_write.engine_warnings(2049)
    assert "2049 leaf nodes" in warning and "at most 1024" in warning and "--split 3" in warning


@pytest.mark.slow
def test_the_cli_prints_the_warning_and_takes_split(tmp_path):
    small = ("--scene", str(SAMPLES / "scenes" / "cherry_blossom.toml"), "--leaves", "1030", "--duration", "0.1")
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path / "a"), *small, "--format", "glb")
    assert r.returncode == 0 and "warning: the glTF animation moves 1030 leaf nodes" in r.stderr, r.stderr
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path / "b"), *small, "--format", "glb", "--split", "2")
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr
    assert sorted(p.name for p in (tmp_path / "b").glob("*.glb")) == [
        "cherry_blossom.glb", "cherry_blossom_part1.glb", "cherry_blossom_part2.glb"]
