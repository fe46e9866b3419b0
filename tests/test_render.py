"""The reference compositor and `leafusd render` / `leafusd validate`: renders against committed references,
USD against glTF, the numpy glTF sampler against tinygltf, and bad input."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pygltflib as gl
import pytest

from leafusd import render, validate
from leafusd.compositor import Compositor, psnr
from leafusd.errors import InputError
from leafusd.files import image, jsonio

from .conftest import run_cli, sample_tinygltf

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ROOT / "tests" / "reference"
sys.path.insert(0, str(REFERENCE))
import regenerate  # noqa: E402  (the script that made the references: same scenes, same settings)

#: Renders of the same files by the same compositor differ only by platform rounding; 40 dB is far above that
#: and far below what a one-pixel shift or a swapped side gives (both tested below).
REFERENCE_PSNR = 40.0
#: USD and glTF renders of one export must agree this well (issue 7).
FORMATS_PSNR = 45.0


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    """Each reference's export folder, which holds autumn_street.usdc, .glb and .gltf."""
    out = {}
    for ref in regenerate.REFERENCES:
        folder = tmp_path_factory.mktemp(ref)
        regenerate.export_sample(ref, folder)
        out[ref] = folder
    return out


@pytest.fixture(scope="module")
def cherry(tmp_path_factory):
    from leafusd import export
    from leafusd.exchange import scenefile

    folder = tmp_path_factory.mktemp("cherry")
    patterns = jsonio.read(ROOT / "samples" / "patterns" / "maple.json", "leafusd.patterns")
    cfg = scenefile.load_scene(ROOT / "samples" / "scenes" / "cherry_blossom.toml", leaves=40, duration=1.0)
    export.export(patterns, cfg, folder, formats=["usdc", "glb"])
    return folder


def reference(ref: str) -> tuple[dict, list[np.ndarray]]:
    manifest = jsonio.read(REFERENCE / ref / "manifest.json", "leafusd.reference")
    return manifest, [image.read_rgb(REFERENCE / ref / f) for f in manifest["files"]]


def renders(path: Path, manifest: dict) -> np.ndarray:
    return render.render_frames(render.read_scene(path), manifest["frames"], tuple(manifest["size"]))


@pytest.mark.parametrize("ref", regenerate.REFERENCES)
@pytest.mark.parametrize("suffix", ["usdc", "glb", "gltf"])
@pytest.mark.slow
def test_renders_match_the_committed_references(samples, ref, suffix):
    manifest, refs = reference(ref)
    for got, want in zip(renders(samples[ref] / f"autumn_street.{suffix}", manifest), refs, strict=True):
        assert psnr(got, want) >= REFERENCE_PSNR


@pytest.mark.slow
def test_a_one_pixel_shift_fails_the_reference(samples):
    manifest, refs = reference("autumn_street")
    got = renders(samples["autumn_street"] / "autumn_street.usdc", manifest)
    for axis in (0, 1):
        assert min(psnr(np.roll(g, 1, axis=axis), w) for g, w in zip(got, refs, strict=True)) < REFERENCE_PSNR


@pytest.mark.parametrize("ref", regenerate.REFERENCES)
@pytest.mark.slow
def test_swapped_sides_fail_the_reference(samples, tmp_path, ref):
    """A writer that put the back sprite on the front (and the front on the back) is caught, in both modes."""
    folder = samples[ref]
    doc = json.loads((folder / "autumn_street.gltf").read_text())
    by_name = {m["name"]: m for m in doc["materials"]}
    for name, mat in by_name.items():
        if name.endswith("_front"):
            back = by_name[name[: -len("_front")] + "_back"]
            front_tex = mat["pbrMetallicRoughness"]["baseColorTexture"]["index"]
            mat["pbrMetallicRoughness"]["baseColorTexture"]["index"] = \
                back["pbrMetallicRoughness"]["baseColorTexture"]["index"]
            back["pbrMetallicRoughness"]["baseColorTexture"]["index"] = front_tex
    shutil.copytree(folder / "textures", tmp_path / "textures")
    shutil.copy(folder / "autumn_street.bin", tmp_path)
    (tmp_path / "autumn_street.gltf").write_text(json.dumps(doc))
    manifest, refs = reference(ref)
    got = renders(tmp_path / "autumn_street.gltf", manifest)
    assert min(psnr(g, w) for g, w in zip(got, refs, strict=True)) < REFERENCE_PSNR


@pytest.mark.parametrize("ref", [*regenerate.REFERENCES, "cherry"])
@pytest.mark.slow
def test_usd_and_gltf_renders_agree(samples, cherry, ref):
    folder, name = (cherry, "cherry_blossom") if ref == "cherry" else (samples[ref], "autumn_street")
    usd_scene = render.read_scene(folder / f"{name}.usdc")
    gltf_scene = render.read_scene(folder / f"{name}.glb")
    frames = range(0, usd_scene.frames, 7)
    a = render.render_frames(usd_scene, frames, (320, 180))
    b = render.render_frames(gltf_scene, frames, (320, 180))
    assert min(psnr(x, y) for x, y in zip(a, b, strict=True)) >= FORMATS_PSNR


@pytest.mark.interop
def test_numpy_gltf_sampler_agrees_with_tinygltf(samples, tinygltf):
    """The compositor's own glTF animation sampling (LINEAR, slerp, STEP) against tinygltf at every frame."""
    for ref in regenerate.REFERENCES:
        path = samples[ref] / "autumn_street.glb"
        rs = render.read_scene(path)
        data = sample_tinygltf(tinygltf, path, np.arange(rs.frames) / rs.fps)
        checked = 0
        for card in rs.cards:  # a leaf's two cards are its mesh's primitives, "<leaf>/0" and "<leaf>/1"
            node = card.name.split("/")[0]
            if node in data["nodes"]:
                np.testing.assert_allclose(card.world, np.array(data["nodes"][node]).reshape(-1, 4, 4), atol=1e-6)
                checked += 1
        assert checked == len(rs.cards)


@pytest.mark.slow
def test_pointinstancer_renders_like_the_xforms(tmp_path):
    from leafusd import export
    from leafusd.exchange import scenefile

    patterns = jsonio.read(ROOT / "samples" / "patterns" / "maple.json", "leafusd.patterns")
    cfg = scenefile.load_scene(ROOT / "samples" / "scenes" / "autumn_street.toml", leaves=30, duration=1.0)
    export.export(patterns, cfg, tmp_path / "x", formats=["usdc"], instancing="xform")
    export.export(patterns, cfg, tmp_path / "p", formats=["usdc"], instancing="pointinstancer")
    frames = [0, 12, 29]
    a = render.render_frames(render.read_scene(tmp_path / "x" / "autumn_street.usdc"), frames, (320, 180))
    b = render.render_frames(render.read_scene(tmp_path / "p" / "autumn_street.usdc"), frames, (320, 180))
    # quath orientations move card edges by a fraction of a pixel here and there
    assert min(psnr(x, y) for x, y in zip(a, b, strict=True)) >= 35.0


@pytest.mark.slow
def test_parallel_renders_equal_serial_ones(samples):
    scene = render.read_scene(samples["autumn_street"] / "autumn_street.glb")
    serial = render.render_frames(scene, range(0, 40), (160, 90))
    parallel = render.render_frames(scene, range(0, 40), (160, 90), jobs=2)
    assert np.array_equal(serial, parallel)


@pytest.mark.slow
def test_cli_writes_frames_mp4_and_gif(samples, tmp_path):
    glb = samples["autumn_street"] / "autumn_street.glb"
    r = run_cli("render", str(glb), "-o", str(tmp_path / "frames"), "--frames", "10:13", "--size", "160x90")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == [
        "frame_00010.png", "frame_00011.png", "frame_00012.png"]
    assert image.read_rgb(tmp_path / "frames" / "frame_00010.png").shape == (90, 160, 3)
    r = run_cli("render", str(glb), "-o", str(tmp_path / "a.mp4"), "--frames", "0:20", "--size", "160x90")
    assert r.returncode == 0, r.stderr
    import cv2

    cap = cv2.VideoCapture(str(tmp_path / "a.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 20 and int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) == 160
    r = run_cli("render", str(glb), "-o", str(tmp_path / "a.gif"), "--frames", "0:20", "--size", "160x90")
    assert r.returncode == 0, r.stderr
    from PIL import Image

    gif = Image.open(tmp_path / "a.gif")
    assert gif.n_frames == 10 and gif.size == (160, 90)  # every other frame, as documented
    gif.seek(9)
    last = np.asarray(gif.convert("RGB"))
    want = render.render_frames(render.read_scene(glb), [18], (160, 90))[0]
    assert np.abs(last.astype(int) - want).mean() < 12  # a 255-colour palette of the same frame


@pytest.mark.slow
def test_reference_out_then_validate(samples, tmp_path):
    folder = samples["autumn_street"]
    ref = tmp_path / "ref"
    r = run_cli("render", str(folder / "autumn_street.usdc"), "--reference-out", str(ref), "--size", "160x90")
    assert r.returncode == 0, r.stderr
    assert jsonio.read(ref / "manifest.json", "leafusd.reference")["size"] == [160, 90]
    r = run_cli("validate", str(folder), "--reference", str(ref), "--json")
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads(r.stdout)["summary"]
    assert report["passed"] and {c["check"] for c in report["checks"]} == {
        "usd-validation", "gltf-validator", "self-contained", "formats-agree", "reference"}
    # a reference that no longer matches (another leaf scene) fails the folder
    bad = tmp_path / "bad"
    shutil.copytree(ref, bad)
    first = jsonio.read(bad / "manifest.json", "leafusd.reference")["files"][0]
    img = image.read_rgb(bad / first)
    image.write_png(bad / first, np.roll(img, 2, axis=1))
    r = run_cli("validate", str(folder), "--reference", str(bad))
    assert r.returncode == 1
    assert "FAIL  reference" in r.stdout and "failed" in r.stdout.splitlines()[-1]


@pytest.mark.slow
def test_validate_says_when_it_skips_the_gltf_validator(samples, monkeypatch):
    from leafusd.exchange import gltf_validate

    monkeypatch.setattr(gltf_validate, "node_modules", lambda: None)
    findings = validate.validate(samples["autumn_street_tilt"])
    skipped = [f for f in findings if f.check == "gltf-validator"]
    assert skipped and all(f.status == "skip" and "npm install gltf-validator" in f.detail for f in skipped)
    assert not any(f.status == "fail" for f in findings)


# ---------------------------------------------------------------------------------------------- bad input
def foreign_gltf(path: Path, *, camera: bool) -> None:
    """A glTF that leafusd did not write: one textured quad, turning, with or without a camera."""
    doc = gl.GLTF2(asset=gl.Asset(version="2.0"), scene=0)
    png = (ROOT / "samples" / "sprites" / "maple_00.png").read_bytes()
    pts = np.array([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]], np.float32)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    times = np.array([0, 1], np.float32)
    rot = np.array([[0, 0, 0, 1], [0, 0, 0.7071068, 0.7071068]], np.float32)
    blob = pts.tobytes() + uv.tobytes() + idx.tobytes() + b"\0\0" + times.tobytes() + rot.tobytes() + png
    lengths = [48, 32, 12, 8, 32, len(png)]
    offsets = [0, 48, 80, 94, 102, 134]  # the indices are padded to 14 bytes, so the times stay 4-aligned
    doc.buffers = [gl.Buffer(byteLength=len(blob))]
    doc.bufferViews = [gl.BufferView(buffer=0, byteOffset=o, byteLength=n)
                       for o, n in zip(offsets, lengths, strict=True)]
    doc.accessors = [
        gl.Accessor(bufferView=0, componentType=gl.FLOAT, count=4, type="VEC3", min=[-0.5, -0.5, 0],
                    max=[0.5, 0.5, 0]),
        gl.Accessor(bufferView=1, componentType=gl.FLOAT, count=4, type="VEC2"),
        gl.Accessor(bufferView=2, componentType=gl.UNSIGNED_SHORT, count=6, type="SCALAR"),
        gl.Accessor(bufferView=3, componentType=gl.FLOAT, count=2, type="SCALAR", min=[0], max=[1]),
        gl.Accessor(bufferView=4, componentType=gl.FLOAT, count=2, type="VEC4")]
    doc.images = [gl.Image(bufferView=5, mimeType="image/png")]
    doc.textures = [gl.Texture(source=0)]
    doc.materials = [gl.Material(pbrMetallicRoughness=gl.PbrMetallicRoughness(
        baseColorTexture=gl.TextureInfo(index=0)), alphaMode="MASK", alphaCutoff=0.5)]
    doc.meshes = [gl.Mesh(primitives=[gl.Primitive(attributes=gl.Attributes(POSITION=0, TEXCOORD_0=1), indices=2,
                                                   material=0)])]
    doc.nodes = [gl.Node(name="card", mesh=0)]
    if camera:
        doc.cameras = [gl.Camera(type="perspective", perspective=gl.Perspective(yfov=0.8, aspectRatio=1.0,
                                                                                 znear=0.1))]
        doc.nodes.append(gl.Node(name="cam", camera=0, translation=[0, 0, 3]))
    doc.scenes = [gl.Scene(nodes=list(range(len(doc.nodes))))]
    doc.animations = [gl.Animation(samplers=[gl.AnimationSampler(input=3, output=4)],
                                   channels=[gl.AnimationChannel(sampler=0, target=gl.AnimationChannelTarget(
                                       node=0, path="rotation"))])]
    doc.set_binary_blob(blob)
    path.write_bytes(b"".join(doc.save_to_bytes()))


def test_a_foreign_file_without_a_camera_renders_from_the_default_view(tmp_path):
    foreign_gltf(tmp_path / "foreign.glb", camera=False)
    r = run_cli("render", str(tmp_path / "foreign.glb"), "-o", str(tmp_path / "f"), "--size", "64x64")
    assert r.returncode == 0, r.stderr
    assert "has no camera" in r.stdout and "default view" in r.stdout
    frames = sorted((tmp_path / "f").iterdir())
    assert len(frames) == 31  # 1 s at the default 30 fps, both ends included
    first = image.read_rgb(frames[0])
    assert (first.sum(axis=2) > 0).mean() > 0.2  # the quad fills much of the default view
    foreign_gltf(tmp_path / "cam.glb", camera=True)
    scene = render.read_scene(tmp_path / "cam.glb")
    assert not scene.camera.default and scene.camera.fov == pytest.approx(np.degrees(0.8))
    img = Compositor(scene, (64, 64)).render(0)
    assert (img.sum(axis=2) > 0).any()


@pytest.mark.slow
def test_a_missing_texture_names_the_file(samples, tmp_path):
    folder = tmp_path / "copy"
    shutil.copytree(samples["autumn_street"], folder)
    victim = sorted((folder / "textures").glob("*_front.png"))[0]
    victim.unlink()
    for suffix in ("gltf", "usdc"):
        r = run_cli("render", str(folder / f"autumn_street.{suffix}"), "-o", str(tmp_path / "o"))
        assert r.returncode == 2 and victim.name in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_a_frame_range_outside_the_animation_is_refused(samples, tmp_path):
    r = run_cli("render", str(samples["autumn_street"] / "autumn_street.glb"), "-o", str(tmp_path / "o"),
                "--frames", "80:200")
    assert r.returncode == 2 and "outside the animation" in r.stderr and "0 to 89" in r.stderr
    r = run_cli("render", str(samples["autumn_street"] / "autumn_street.glb"), "-o", str(tmp_path / "o"),
                "--frames", "ten")
    assert r.returncode == 2 and "A:B" in r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_corrupt_glb_is_refused(samples, tmp_path):
    data = (samples["autumn_street"] / "autumn_street.glb").read_bytes()
    (tmp_path / "cut.glb").write_bytes(data[: len(data) // 3])
    (tmp_path / "junk.glb").write_bytes(b"not a glb at all")
    for name in ("cut.glb", "junk.glb"):
        r = run_cli("render", str(tmp_path / name), "-o", str(tmp_path / "o"))
        assert r.returncode == 2 and name in r.stderr and "Traceback" not in r.stderr, r.stderr
    (tmp_path / "x.obj").write_bytes(b"")
    with pytest.raises(InputError, match="not a file leafusd reads"):
        render.read_scene(tmp_path / "x.obj")


def _edit_glb(src: Path, dst: Path, edit) -> Path:
    """A copy of a .glb whose JSON chunk ``edit`` changed (the BIN chunk kept)."""
    import struct

    data = src.read_bytes()
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20: 20 + jlen])
    edit(doc)
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    rest = data[20 + jlen:]
    body = struct.pack("<I4s", len(text), b"JSON") + text + rest
    dst.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    return dst


def _set(path: list, value):
    def edit(doc):
        obj = doc
        for key in path[:-1]:
            obj = obj[key]
        obj[path[-1]] = value
    return edit


@pytest.mark.parametrize("what, edit", [
    ("scene out of range", _set(["scene"], 7)),
    ("mesh out of range", _set(["nodes", 3, "mesh"], 99)),
    ("child out of range", _set(["nodes", 0, "children"], [1, 999])),
    ("texture out of range", _set(["materials", 0, "pbrMetallicRoughness", "baseColorTexture", "index"], 99)),
    ("accessor type", _set(["accessors", 1, "type"], "MAT3")),
    ("component type", _set(["accessors", 1, "componentType"], 5124)),
    ("sampler input", _set(["animations", 0, "samplers", 0, "input"], 10 ** 6)),
    ("frames", _set(["scenes", 0, "extras", "leafusd", "frames"], "many")),
    ("a cycle", _set(["nodes", 0, "children"], [0])),
])
@pytest.mark.slow
def test_a_malformed_glb_gets_a_clear_error(samples, tmp_path, what, edit):
    bad = _edit_glb(samples["autumn_street"] / "autumn_street.glb", tmp_path / "bad.glb", edit)
    r = run_cli("render", str(bad), "-o", str(tmp_path / "o"), "--frames", "0", "--size", "32x18")
    assert r.returncode == 2, (what, r.stderr)
    assert "bad.glb" in r.stderr and "internal error" not in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_a_corrupt_usd_file_gets_a_clear_error(samples, tmp_path):
    data = (samples["autumn_street"] / "autumn_street.usdc").read_bytes()
    (tmp_path / "cut.usdc").write_bytes(data[: len(data) // 2])
    (tmp_path / "junk.usda").write_text("#usda 1.0\ndef Xform \"a\" {{{\n")
    for name in ("cut.usdc", "junk.usda"):
        r = run_cli("render", str(tmp_path / name), "-o", str(tmp_path / "o"))
        assert r.returncode == 2 and name in r.stderr and "USD cannot open" in r.stderr, r.stderr


@pytest.mark.slow
def test_validate_reports_every_asset_when_some_are_broken(samples, tmp_path):
    folder = tmp_path / "mixed"
    shutil.copytree(samples["autumn_street"], folder)
    (folder / "zz.glb").write_bytes(b"junk")
    (folder / "zz.usda").write_text("#usda 1.0\ndef Xform \"a\" {{{\n")
    r = run_cli("validate", str(folder), "--json")
    assert r.returncode == 1, r.stderr
    report = json.loads(r.stdout)["summary"]
    by = {(c["check"], c["asset"]): c for c in report["checks"]}
    assert by[("gltf-validator", "autumn_street.glb")]["status"] == "pass"  # the good files still validate
    assert by[("gltf-validator", "zz.glb")]["status"] == "fail"
    assert by[("usd-validation", "zz.usda")]["status"] == "fail"
    assert by[("formats-agree", "autumn_street.glb")]["status"] == "pass"
    assert by[("formats-agree", "zz.glb")]["status"] == "fail"


@pytest.mark.slow
def test_reference_out_refuses_a_background(samples, tmp_path):
    r = run_cli("render", str(samples["autumn_street"] / "autumn_street.glb"), "--reference-out",
                str(tmp_path / "ref"), "--background", str(ROOT / "samples" / "backgrounds" / "autumn_forest.png"))
    assert r.returncode == 2 and "--background" in r.stderr and not (tmp_path / "ref").exists()


def test_a_zero_cutoff_draws_only_the_card(tmp_path):
    foreign_gltf(tmp_path / "f.glb", camera=True)
    scene = render.read_scene(tmp_path / "f.glb")
    half = Compositor(scene, (64, 64)).render(0, coverage=True).sum()
    scene.cards[0].cutoff = 0.0
    zero = Compositor(scene, (64, 64)).render(0, coverage=True).sum()
    assert half <= zero <= half * 1.5 + 20  # more texels pass, but not the warp's empty border


def test_a_foreign_usd_stage_renders(tmp_path):
    """A stage leafusd did not write: an animated Xform holding a textured pentagon (drawn triangle by triangle)
    and a textured quad, under a camera, at 24 fps."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

    image.write_png(tmp_path / "leaf.png", np.full((32, 32, 4), [200, 60, 40, 255], np.uint8))  # opaque: shapes
    stage = Usd.Stage.CreateNew(str(tmp_path / "foreign.usda"))
    stage.SetTimeCodesPerSecond(24)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(11)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    spin = UsdGeom.Xform.Define(stage, "/Spin")
    op = spin.AddRotateZOp()
    op.Set(0.0, 0)
    op.Set(90.0, 11)
    material = UsdShade.Material.Define(stage, "/Mat")
    shader = UsdShade.Shader.Define(stage, "/Mat/PS")
    shader.CreateIdAttr("UsdPreviewSurface")
    tex = UsdShade.Shader.Define(stage, "/Mat/Tex")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("leaf.png")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    shader.CreateInput("opacity", Sdf.ValueTypeNames.Float).ConnectToSource(
        tex.CreateOutput("a", Sdf.ValueTypeNames.Float))
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    angles = np.radians(90 + 72 * np.arange(5))
    shapes = {"pentagon": (np.c_[np.cos(angles), np.sin(angles), np.zeros(5)] * 0.5 + [-0.6, 0, 0], [5]),
              "quad": (np.array([[0.1, -0.5, 0], [1.1, -0.5, 0], [1.1, 0.5, 0], [0.1, 0.5, 0]]), [4])}
    for name, (pts, counts) in shapes.items():
        mesh = UsdGeom.Mesh.Define(stage, f"/Spin/{name}")
        mesh.CreatePointsAttr([Gf.Vec3f(*p) for p in pts])
        mesh.CreateFaceVertexCountsAttr(counts)
        mesh.CreateFaceVertexIndicesAttr(list(range(len(pts))))
        st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                     UsdGeom.Tokens.vertex)
        st.Set([Gf.Vec2f(*((p[:2] - pts[:, :2].min(0)) / np.ptp(pts[:, :2], 0))) for p in pts])
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 8))  # USD's default 50 mm lens: 17.4 degrees, 2.4 m high here
    stage.GetRootLayer().Save()
    scene = render.read_scene(tmp_path / "foreign.usda")
    assert scene.fps == 24 and scene.frames == 12 and not scene.camera.default
    assert {c.name for c in scene.cards} == {"pentagon", "quad"} and not scene.cards[0].quad
    comp = Compositor(scene, (96, 96))
    first, last = comp.render(0, coverage=True), comp.render(11, coverage=True)
    left, right = first[:, :48].sum(), first[:, 48:].sum()
    assert left > 100 and right > 100  # both shapes drawn, the pentagon on the left
    # turned 90 degrees counter-clockwise: the quad (on the right) is now above the centre, the pentagon below
    top, bottom = last[:48].sum(), last[48:].sum()
    assert top == pytest.approx(right, rel=0.2) and bottom == pytest.approx(left, rel=0.2)
    assert first[:48].sum() == pytest.approx(first[48:].sum(), rel=0.2)
