"""USD export: stage structure, round trip against the scene model, validation, PointInstancer, usdz, bad input."""

import shutil
import zipfile

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdShade

from leafusd import export, scene
from leafusd.exchange import layout, scenefile, usd_read, usd_validate, usd_write
from leafusd.exchange.layout import ExportLayout
from leafusd.files import jsonio, schema

from .conftest import run_cli

SAMPLES = schema.SCHEMA_DIR.parent / "samples"
PATTERNS = SAMPLES / "patterns" / "maple.json"
SCENE = SAMPLES / "scenes" / "autumn_street.toml"


def model_matrices(tracks, i, frames, *, hidden_scale_zero=False):
    """Column-vector world matrices T·R·S of leaf i at integer frames, from the scene model (with a zero scale
    where the leaf is hidden, as the Xform form writes it, when ``hidden_scale_zero``)."""
    scale = tracks.exported_scale() if hidden_scale_zero else tracks.scale
    out = []
    for f in frames:
        w, x, y, z = tracks.orientation[i, f]
        r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        m = np.eye(4)
        m[:3, :3] = r * scale[i, f]
        m[:3, 3] = tracks.position[i, f]
        out.append(m)
    return np.array(out)


def assert_transform(got, want, *, metres=2e-6, angle=1e-6):
    """Translation within ``metres``; the linear part within ``angle`` radians times its scale.

    The stage stores translate as float3, orient as quatd and scale as float3, so float32 bounds the
    agreement (about 6e-8 relative). A quatf orient would not do: USD turns an orient into a matrix through
    acos of its real part, which in float32 is up to 3e-4 rad off near the identity
    (test_small_rotations_survive_usds_orient_evaluation).
    """
    got, want = np.asarray(got), np.asarray(want)
    np.testing.assert_allclose(got[..., :3, 3], want[..., :3, 3], atol=metres)
    np.testing.assert_allclose(got[..., :3, :3], want[..., :3, :3], atol=angle * np.abs(want[..., :3, :3]).max())


def test_small_rotations_survive_usds_orient_evaluation(tmp_path):
    """A leaf turned by 0.5 mrad: USD's matrix has the right angle (a quatf orient would give 0 or 0.7 mrad)."""
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SCENE, leaves=2, duration=0.2)
    tracks = scene.build_tracks(patterns, cfg)
    for angle in (5e-4, 2e-3):
        tracks.orientation[0, :] = [np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)]
        layout = ExportLayout(tracks=tracks, name="s", folder=tmp_path, species=tuple(s.name for s in cfg.species),
                              textures=(("a.png", "b.png"),) * len(cfg.species), background=None)
        usd_write.write_stage(tmp_path / "s.usdc", layout)
        m = usd_read.read_leaf_transforms(tmp_path / "s.usdc", tracks.ids[:1], np.array([0.0]))[0, 0]
        got = np.arctan2(m[0, 1] / tracks.scale[0, 0, 0], m[0, 0] / tracks.scale[0, 0, 0])
        assert got == pytest.approx(angle, abs=1e-8)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("usd")
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SCENE, leaves=24, duration=3.0)
    summary = export.export(patterns, cfg, out, formats=["usda", "usdc", "usdz"], instancing="xform")
    return out, summary


def test_stage_metadata_camera_and_background(exported):
    out, summary = exported
    for suffix in ("usda", "usdc"):
        stage = Usd.Stage.Open(str(out / f"autumn_street.{suffix}"))
        assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/World")
        assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
        assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
        assert stage.GetTimeCodesPerSecond() == stage.GetFramesPerSecond() == 30.0
        assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 89.0)
        cam = UsdGeom.Camera(stage.GetPrimAtPath("/World/Camera"))
        gf = cam.GetCamera(Usd.TimeCode(0))
        assert gf.GetFieldOfView(gf.FOVVertical) == pytest.approx(40.0, abs=1e-4)
        assert np.array(UsdGeom.Xformable(cam).ComputeLocalToWorldTransform(0))[3, :3] == pytest.approx(
            [0, 1.6, 0])
        assert stage.GetRootLayer().customLayerData["leafusd:background"] == "textures/background.png"
        assert stage.GetPrimAtPath("/World/Background/plate").IsA(UsdGeom.Mesh)


def test_round_trip_gives_the_scene_models_transforms(exported):
    out, summary = exported
    tracks = summary["tracks"]
    frames = np.arange(tracks.frames)
    for suffix in ("usda", "usdc"):
        got = usd_read.read_leaf_transforms(out / f"autumn_street.{suffix}", tracks.ids, frames)
        for i in range(len(tracks.ids)):
            want = model_matrices(tracks, i, frames, hidden_scale_zero=True)
            assert_transform(np.transpose(got[i], (0, 2, 1)), want)


def test_fractional_time_codes_interpolate_between_frames(exported):
    out, summary = exported
    tracks = summary["tracks"]
    got = usd_read.read_leaf_transforms(out / "autumn_street.usdc", tracks.ids[:3], np.array([10.5]))
    for i in range(3):
        mid = 0.5 * (tracks.position[i, 10] + tracks.position[i, 11])
        np.testing.assert_allclose(got[i, 0, 3, :3], mid, atol=2e-6)


def test_appearance_is_time_sampled_visibility_and_the_leaf_turns_its_side_to_the_camera(exported):
    out, summary = exported
    tracks = summary["tracks"]
    stage = Usd.Stage.Open(str(out / "autumn_street.usdc"))
    cache = UsdGeom.XformCache()
    for i, leaf in enumerate(tracks.ids):
        prim = stage.GetPrimAtPath(f"/World/Leaves/{leaf}")
        front = stage.GetPrimAtPath(f"/World/Leaves/{leaf}/{leaf}_front")
        back = stage.GetPrimAtPath(f"/World/Leaves/{leaf}/{leaf}_back")
        for card, z in ((front, 1.0), (back, -1.0)):  # back to back, single-sided, not animated
            mesh = UsdGeom.Mesh(card)
            assert not mesh.GetDoubleSidedAttr().Get() and list(mesh.GetNormalsAttr().Get()[0]) == [0, 0, z]
            assert not UsdGeom.Imageable(card).GetVisibilityAttr().GetNumTimeSamples()
            assert not UsdGeom.Xformable(card).GetOrderedXformOps()
        for f in range(0, tracks.frames, 7):
            leaf_vis = UsdGeom.Imageable(prim).ComputeVisibility(f) != UsdGeom.Tokens.invisible
            assert leaf_vis == tracks.visible[i, f]
            cache.SetTime(Usd.TimeCode(f))
            world = np.array(cache.GetLocalToWorldTransform(prim)).T
            if tracks.visible[i, f]:  # the paper's side faces the view axis
                assert (world[2, 2] > 0) == tracks.front[i, f]
            else:  # a hidden leaf is also scaled to nothing, for Blender, which ignores visibility
                np.testing.assert_array_equal(world[:3, :3], 0.0)
        assert prim.GetAttribute("leafusd:layer").Get() == tracks.layer[i]
        assert prim.GetAttribute("leafusd:depthCoefficient").Get() == pytest.approx(tracks.coefficient[i])
        assert prim.GetAttribute("leafusd:appearFrame").Get() == tracks.appear[i]
        assert list(prim.GetAttribute("leafusd:patterns").Get()) == tracks.patterns[i]
        assert prim.GetAttribute("leafusd:species").Get().startswith("maple")


def test_cards_have_uvs_normals_extents_and_cutout_materials(exported):
    out, _ = exported
    stage = Usd.Stage.Open(str(out / "autumn_street.usda"))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Leaves/leaf_0000/leaf_0000_front"))
    assert len(mesh.GetNormalsAttr().Get()) == 4 and mesh.GetExtentAttr().Get() is not None
    assert UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st").Get() is not None
    material, _ = UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()
    shader = UsdShade.Shader(stage.GetPrimAtPath(f"{material.GetPath()}/PreviewSurface"))
    assert shader.GetInput("opacityThreshold").Get() == 0.5
    assert shader.GetInput("opacity").HasConnectedSource()
    tex = UsdShade.Shader(stage.GetPrimAtPath(f"{material.GetPath()}/Texture"))
    assert tex.GetInput("file").Get().path.startswith("textures/")


def test_every_stage_passes_usd_validation(exported):
    out, _ = exported
    assert usd_validate.validator_count(usdz=False) >= 26 and usd_validate.validator_count(usdz=True) >= 29
    for suffix in ("usda", "usdc", "usdz"):
        assert usd_validate.validate(out / f"autumn_street.{suffix}") == []


def test_usdz_is_self_contained_with_a_usdc_root(exported, tmp_path):
    out, _ = exported
    archive = zipfile.ZipFile(out / "autumn_street.usdz")
    names = archive.namelist()
    assert names[0] == "autumn_street.usdc" and sum(n.endswith(".png") for n in names) == 7
    # the packager's clock time is replaced by one date, so the bytes do not depend on when the export ran
    assert {i.date_time for i in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)} and archive.testzip() is None
    moved = tmp_path / "elsewhere.usdz"
    shutil.copy(out / "autumn_street.usdz", moved)  # no textures beside it
    assert usd_validate.validate(moved) == []


def test_the_folder_can_be_moved(exported, tmp_path):
    out, _ = exported
    dst = tmp_path / "moved"
    shutil.copytree(out, dst)
    assert usd_validate.validate(dst / "autumn_street.usda") == []


def test_validation_catches_a_missing_texture(exported, tmp_path):
    out, _ = exported
    dst = tmp_path / "broken"
    shutil.copytree(out, dst)
    (dst / "textures" / "background.png").unlink()
    errors = usd_validate.validate(dst / "autumn_street.usda")
    assert any("background.png" in e for e in errors)


def test_pointinstancer_form(tmp_path):
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SCENE, leaves=50, duration=2.0)
    summary = export.export(patterns, cfg, tmp_path, formats=["usdc"], instancing="pointinstancer")
    tracks = summary["tracks"]
    path = tmp_path / "autumn_street.usdc"
    assert usd_validate.validate(path) == []
    stage = Usd.Stage.Open(str(path))
    inst = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Leaves/instancer"))
    assert inst.GetOrientationsAttr().GetTypeName() == Sdf.ValueTypeNames.QuathArray
    for f in (0, 17, 59):
        np.testing.assert_allclose(np.array(inst.GetPositionsAttr().Get(f)), tracks.position[:, f], atol=1e-5)
        q = np.array([[o.GetReal(), *o.GetImaginary()] for o in inst.GetOrientationsAttr().Get(f)])
        dots = np.abs(np.sum(q * tracks.orientation[:, f], axis=1)) / np.linalg.norm(q, axis=1)
        assert np.degrees(2 * np.arccos(np.clip(dots, 0, 1))).max() < 0.1  # half precision
        hidden = set(inst.GetInvisibleIdsAttr().Get(f))
        assert hidden == set(np.flatnonzero(~tracks.visible[:, f]))
        np.testing.assert_array_equal(inst.GetProtoIndicesAttr().Get(f), tracks.species)  # both sides in each
        assert np.array(inst.GetVelocitiesAttr().Get(f)).shape == (50, 3)
    # the instance world transforms agree with the scene model (invisible instances are left out)
    xf = inst.ComputeInstanceTransformsAtTime(Usd.TimeCode(17), Usd.TimeCode(17))
    shown = np.flatnonzero(tracks.visible[:, 17])
    assert len(xf) == len(shown)
    for j, i in enumerate(shown):
        assert_transform(np.array(xf[j]).T, model_matrices(tracks, i, [17])[0], angle=2e-3)  # quath


@pytest.mark.slow
def test_auto_instancing_switches_above_the_documented_count(tmp_path, monkeypatch):
    monkeypatch.setattr(layout, "AUTO_POINTINSTANCER", 10)
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    small = export.export(patterns, scenefile.load_scene(SCENE, leaves=10, duration=1.0), tmp_path / "a",
                          formats=["usda"])
    big = export.export(patterns, scenefile.load_scene(SCENE, leaves=11, duration=1.0), tmp_path / "b",
                        formats=["usda"])
    assert (small["instancing"], big["instancing"]) == ("xform", "pointinstancer")


@pytest.mark.slow
def test_same_scene_same_bytes(tmp_path):
    for name in ("a", "b"):
        r = run_cli("export", str(PATTERNS), "-o", str(tmp_path / name), "--scene", str(SCENE), "--leaves", "6",
                    "--duration", "1", "--format", "usda,usdc,usdz", "--quiet")
        assert r.returncode == 0, r.stderr
    for f in ("autumn_street.usda", "autumn_street.usdc", "autumn_street.usdz", "textures/maple_round_back.png"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()


def test_tilt_mode_exports_and_validates(tmp_path):
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path), "--scene",
                str(SAMPLES / "scenes" / "cherry_blossom.toml"), "--leaves", "8", "--duration", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    for suffix in ("usda", "usdc", "usdz"):
        assert usd_validate.validate(tmp_path / f"cherry_blossom.{suffix}") == []


# ------------------------------------------------------------------------------------------- bad input
def test_existing_output_needs_force(tmp_path):
    args = ["export", str(PATTERNS), "-o", str(tmp_path), "--leaves", "3", "--duration", "0.5", "--format", "usda"]
    assert run_cli(*args).returncode == 0
    before = (tmp_path / "leaffall.usda").read_bytes()
    r = run_cli(*args, "--seed", "5")
    assert r.returncode == 2 and "already holds leaffall.usda" in r.stderr and "pass --force" in r.stderr
    r = run_cli(*args, "--name", "other")  # another export would overwrite the shared textures
    assert r.returncode == 2 and "textures/maple_front.png" in r.stderr
    assert (tmp_path / "leaffall.usda").read_bytes() == before
    assert run_cli(*args, "--seed", "5", "--force").returncode == 0


def test_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = run_cli("export", str(PATTERNS), "-o", str(blocker / "out"), "--leaves", "3", "--format", "usda")
    assert r.returncode == 2 and "cannot create the output folder" in r.stderr


def test_sprite_that_is_not_an_image(tmp_path):
    (tmp_path / "leaf.png").write_bytes(b"GIF89a not really")
    (tmp_path / "s.toml").write_text('[[species]]\nname = "x"\nsprite = "leaf.png"\n')
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path / "out"), "--scene", str(tmp_path / "s.toml"))
    assert r.returncode == 2 and "leaf.png: not an image" in r.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").glob("*.usd*"))


def test_zero_leaves(tmp_path):
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path), "--leaves", "0")
    assert r.returncode == 2 and "leaves: 0 is less than the minimum of 1" in r.stderr


def test_no_half_written_stage_on_failure(tmp_path, monkeypatch):
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(None, leaves=3, duration=0.5)

    def boom(*a, **k):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(usd_write, "_camera", boom)
    with pytest.raises(RuntimeError):
        export.export(patterns, cfg, tmp_path, formats=["usda"], instancing="xform")
    assert list(tmp_path.glob("*.usda")) == [] and list(tmp_path.glob(".*.usda")) == []


@pytest.mark.slow
def test_export_from_features_and_from_videos(tmp_path, footage):
    r = run_cli("export", str(SAMPLES / "features" / "maple_small.json"), "-o", str(tmp_path / "f"),
                "--leaves", "4", "--duration", "0.5", "--format", "usda", "--quiet")
    assert r.returncode == 0, r.stderr
    r = run_cli("export", str(footage), "-o", str(tmp_path / "v"), "--leaves", "4", "--duration", "0.5",
                "--format", "usda", "--quiet")
    assert r.returncode == 0, r.stderr
    assert usd_validate.validate(tmp_path / "v" / "leaffall.usda") == []


def test_scene_model_is_what_usd_gets(exported):
    # the exporter writes the same tracks the scene model builds for the same inputs
    out, summary = exported
    again = scene.build_tracks(jsonio.read(PATTERNS, "leafusd.patterns"),
                               scenefile.load_scene(SCENE, leaves=24, duration=3.0))
    np.testing.assert_array_equal(again.position, summary["tracks"].position)
