"""Writing USD stages of an export (.usda, .usdc, .usdz). Only the ``usd_*`` modules import pxr.

Stage layout
------------
``/World`` (defaultPrim; upAxis Y; metersPerUnit 1; timeCodesPerSecond = framesPerSecond = output fps; time code f
is output frame f):

- ``/World/Camera``: the scene's camera, at ``(0, height, 0)`` looking along -Z; with flat layers orthographic,
  its apertures the frame itself in tenths of a metre (``Gf.Camera.APERTURE_UNIT``).
- ``/World/Background``: the plate as an unlit-looking textured card behind the deepest layer (also named in the
  layer's customLayerData as ``leafusd:background``).
- ``/World/Looks/<species>_front``, ``_back``: UsdPreviewSurface materials whose UsdUVTexture's alpha drives
  opacity, with ``opacityThreshold`` the layout's cut-off (``layout.ALPHA_CUTOFF``) for cut-outs. Textures sit
  beside the stage under ``textures/``.
- Xform form: ``/World/Leaves/leaf_NNNN`` Xforms with time-sampled ``translate`` (float3), ``orient`` (quatd: USD
  evaluates a quatf near identity through acos of its float real part, up to 3e-4 rad off) and ``scale`` (float3) at
  every output frame and time-sampled ``visibility`` (hidden before the leaf appears and after it is removed);
  children ``leaf_NNNN_front`` and ``leaf_NNNN_back``, single-sided card meshes back to back (front +Z, back
  -Z): the leaf's ``orient`` turns the side it shows to the camera in either mode, as in the glTF asset, and
  nothing else is animated. Blender's USD importer ignores ``visibility``, so each hide is also a zero scale: the
  leaf's ``scale`` is zero while it is hidden, and changes as a step (two samples ``STEP`` apart). Per-leaf
  metadata: ``leafusd:layer``, ``leafusd:depthCoefficient`` (c_k, the layer's screen-space coefficient),
  ``leafusd:species``, ``leafusd:appearFrame``, ``leafusd:patterns``.
- PointInstancer form: ``/World/Leaves/instancer`` with time-sampled ``positions``, ``orientations`` (quath),
  ``scales``, ``protoIndices`` (the species: one prototype each, its two cards back to back), ``invisibleIds`` and
  ``velocities``; ``ids`` are the leaf numbers.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..scene.model import card_geometry

try:
    from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, UsdUtils, Vt
except ImportError:  # pragma: no cover - usd-core is a dependency
    raise ImportError("USD export needs usd-core: pip install usd-core") from None

from ..files.atomic import atomic_path, no_space
from ..files.stderr import held_stderr
from ..files.zipdate import fix_zip_dates
from . import usdtext
from .layout import ExportLayout
from .usd_diagnostics import quiet, write_failed

#: A show/hide step is authored as two samples this many frames apart, so it does not fade over a frame.
STEP = 1e-3
FOCAL_MM = 35.0


def _mesh(stage: Usd.Stage, path: str, geometry: tuple) -> UsdGeom.Mesh:
    """A card, ``(points, st, normal)`` of :func:`card_geometry`, as a UsdGeom.Mesh at ``path``."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    pts, st, normal = geometry
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(np.tile(normal, (4, 1))))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([pts.min(axis=0), pts.max(axis=0)])))
    mesh.CreateDoubleSidedAttr(False)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    primvar = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                      UsdGeom.Tokens.vertex)
    primvar.Set(Vt.Vec2fArray.FromNumpy(st))
    return mesh


def _material(stage: Usd.Stage, path: str, texture: str, *, cutoff: float | None) -> UsdShade.Material:
    """A UsdPreviewSurface of ``texture``; a cut-out at alpha ``cutoff``, or opaque when it is None."""
    material = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/PreviewSurface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.8)
    shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    reader = UsdShade.Shader.Define(stage, f"{path}/stReader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    tex = UsdShade.Shader.Define(stage, f"{path}/Texture")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(texture))
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("clamp")
    tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("clamp")
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
    rgb = tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(rgb)
    shader.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(rgb)
    if cutoff is not None:
        alpha = tex.CreateOutput("a", Sdf.ValueTypeNames.Float)
        shader.CreateInput("opacity", Sdf.ValueTypeNames.Float).ConnectToSource(alpha)
        shader.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(cutoff)
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return material


def _bind(prim: Usd.Prim, material: UsdShade.Material) -> None:
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material)


def _camera(stage: Usd.Stage, layout: ExportLayout) -> None:
    tracks = layout.tracks
    cam = UsdGeom.Camera.Define(stage, "/World/Camera")
    fov, aspect = tracks.camera["fov"], tracks.camera["aspect"]
    if layout.orthographic:  # the aperture is the frame itself, in tenths of a scene unit (Gf.Camera.APERTURE_UNIT)
        vertical = 2.0 * tracks.camera["half_height"] / Gf.Camera.APERTURE_UNIT
    else:
        vertical = 2.0 * FOCAL_MM * np.tan(np.radians(fov) / 2.0)
    cam.CreateFocalLengthAttr(FOCAL_MM)
    cam.CreateVerticalApertureAttr(float(vertical))
    cam.CreateHorizontalApertureAttr(float(vertical * aspect))
    cam.CreateClippingRangeAttr(Gf.Vec2f(*layout.clip))
    cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic if layout.orthographic else UsdGeom.Tokens.perspective)
    UsdGeom.Xformable(cam).AddTranslateOp().Set(Gf.Vec3d(*tracks.camera["position"]))


def _background(stage: Usd.Stage, tracks, texture: str, aspect_image: float) -> None:
    centre, w, h = tracks.background_card(aspect_image)
    xf = UsdGeom.Xform.Define(stage, "/World/Background")
    xf.AddTranslateOp().Set(Gf.Vec3d(*centre.tolist()))
    mesh = _mesh(stage, "/World/Background/plate", card_geometry(w, h))
    _bind(mesh.GetPrim(), _material(stage, "/World/Looks/background", texture, cutoff=None))


def _stage_metadata(stage: Usd.Stage, tracks, name: str) -> None:
    stage.SetMetadata("upAxis", UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(tracks.fps)
    stage.SetFramesPerSecond(tracks.fps)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(tracks.frames - 1)
    stage.SetMetadata("comment", f"{name}: written by leafusd")


# ---------------------------------------------------------------------------------------------- Xform form
# The Xform form is authored as USD text that USD's own parser reads into the layer, which USD then saves as
# .usdc or .usda: the parser takes time samples in faster than the Python API's floor, a bare loop of
# Sdf.Layer.SetTimeSample calls (bench/export_usd.py measures both). usdtext spells the numbers.

def _usda_value(value) -> str:
    """A scalar or tuple in USD text; floats exactly (a float32's double spelled in full)."""
    if isinstance(value, (tuple, list, np.ndarray)):
        return "(" + ", ".join(_usda_value(v) for v in value) + ")"
    return repr(float(value)) if isinstance(value, (float, np.floating)) else str(value)


def _usda_string(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)  # USD text strings take the same escapes as JSON's


def _changes(shown: np.ndarray) -> list[list[int]]:
    """Per row of an (L, F) bool array, the frames where it differs from the frame before."""
    rows, cols = np.nonzero(shown[:, 1:] != shown[:, :-1])
    return [c.tolist() for c in np.split(cols + 1, np.searchsorted(rows, np.arange(1, shown.shape[0])))]


def _step_entries(first: bool, changes: list[int], on: str, off: str, *, hold: bool) -> str:
    """Samples of a value that starts ``on`` if ``first`` (else ``off``) and flips at each frame of ``changes``.
    ``hold`` leaves it at that (token visibility holds); otherwise a sample STEP before each change keeps the old
    value, so a linearly interpolated scale changes within STEP rather than fading over a frame."""
    value = (off, on)
    state = bool(first)
    entries = [f"0: {value[state]},"]
    for f in changes:
        if not hold:
            entries.append(f"{f - STEP!r}: {value[state]},")
        state = not state
        entries.append(f"{f}: {value[state]},")
    return "\n".join(entries)


INHERITED, INVISIBLE = '"inherited"', '"invisible"'


def _card_text(geometry: tuple, material: str) -> str:
    """The body of a card mesh in USD text, without its name and its side samples."""
    pts, st, normal = geometry
    return "\n".join([
        "uniform bool doubleSided = 0",
        f"float3[] extent = [{_usda_value(pts.min(axis=0))}, {_usda_value(pts.max(axis=0))}]",
        "int[] faceVertexCounts = [4]",
        "int[] faceVertexIndices = [0, 1, 2, 3]",
        f"rel material:binding = <{material}>",
        f"normal3f[] normals = [{', '.join([_usda_value(normal)] * 4)}] (\ninterpolation = \"vertex\"\n)",
        f"point3f[] points = [{', '.join(_usda_value(p) for p in pts)}]",
        f"texCoord2f[] primvars:st = [{', '.join(_usda_value(t) for t in st)}] (\ninterpolation = \"vertex\"\n)",
        'uniform token subdivisionScheme = "none"',
        'token visibility = "inherited"',
    ])


def _card_mesh(name: str, body: str) -> str:
    """A leaf's card mesh child."""
    return "\n".join([f'def Mesh "{name}" (\nprepend apiSchemas = ["MaterialBindingAPI"]\n)\n{{', body]) + "\n}"


def _leaves_text(layout: ExportLayout) -> str:
    """``/World/Leaves`` of the Xform form as USD text: each leaf Xform with its metadata, its time-sampled
    translate, orient, scale and visibility, and its two card meshes."""
    tracks, species = layout.tracks, layout.species
    scale = tracks.exported_scale().astype(np.float32)
    translate = usdtext.frame_samples(tracks.position.astype(np.float32))
    # quatd, not quatf: USD turns an orient into a matrix through acos(real part), which a float32 real part
    # near 1 leaves up to 3e-4 rad off for small rotations; (w, x, y, z), as USD text spells quaternions
    orient = usdtext.frame_samples(layout.rotation_wxyz)
    scales = usdtext.frame_samples(scale)
    cards = [tuple(_card_text(card, f"/World/Looks/{name}_{side}")
                   for card, side in zip(layout.side_cards(k), ("front", "back"), strict=True))
             for k, name in enumerate(species)]
    visible = tracks.visible
    visible_changes = _changes(visible)
    parts = ['#usda 1.0\ndef Xform "World"\n{\ndef Scope "Leaves"\n{']
    for i, leaf in enumerate(tracks.ids):
        k = int(tracks.species[i])
        steps = "".join(f"{f - STEP!r}: {_usda_value(scale[i, f - 1])},\n" for f in visible_changes[i])
        patterns = ", ".join(_usda_string(p) for p in tracks.patterns[i])
        parts += [
            f'def Xform "{leaf}"\n{{',
            f"custom int leafusd:appearFrame = {int(tracks.appear[i])}",
            f"custom float leafusd:depthCoefficient = {_usda_value(np.float32(tracks.coefficient[i]))}",
            f"custom int leafusd:layer = {int(tracks.layer[i])}",
            f"custom string[] leafusd:patterns = [{patterns}]",
            f"custom string leafusd:species = {_usda_string(species[k])}",
            'token visibility = "inherited"',
            "token visibility.timeSamples = {\n"
            f"{_step_entries(visible[i, 0], visible_changes[i], INHERITED, INVISIBLE, hold=True)}\n}}",
            f"float3 xformOp:translate.timeSamples = {{\n{translate[i]}\n}}",
            f"quatd xformOp:orient.timeSamples = {{\n{orient[i]}\n}}",
            f"float3 xformOp:scale.timeSamples = {{\n{steps}{scales[i]}\n}}",
            'uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:orient", "xformOp:scale"]',
            *(_card_mesh(f"{leaf}_{side}", cards[k][s]) for s, side in enumerate(("front", "back"))),
            "}",
        ]
    parts.append("}\n}\n")
    return "\n".join(parts)


def _instancer(stage: Usd.Stage, layout: ExportLayout, looks: list[tuple]) -> None:
    tracks = layout.tracks
    UsdGeom.Scope.Define(stage, "/World/Leaves")
    inst = UsdGeom.PointInstancer.Define(stage, "/World/Leaves/instancer")
    protos = UsdGeom.Scope.Define(stage, "/World/Leaves/instancer/Prototypes")
    targets = []
    for k, name in enumerate(layout.species):  # one prototype per species: both cards, back to back
        cards = layout.side_cards(k)
        xf = UsdGeom.Xform.Define(stage, f"{protos.GetPath()}/{name}")
        for s, side in enumerate(("front", "back")):
            m = _mesh(stage, f"{xf.GetPath()}/{name}_{side}", cards[s])
            _bind(m.GetPrim(), looks[k][s])
        targets.append(xf.GetPath())
    inst.CreatePrototypesRel().SetTargets(targets)
    n = len(tracks.ids)
    inst.CreateIdsAttr(Vt.Int64Array.FromNumpy(np.arange(n, dtype=np.int64)))
    attrs = [inst.CreatePositionsAttr(), inst.CreateOrientationsAttr(), inst.CreateScalesAttr(),
             inst.CreateVelocitiesAttr(), inst.CreateProtoIndicesAttr(), inst.CreateInvisibleIdsAttr()]
    paths = [a.GetPath() for a in attrs]
    layer = stage.GetRootLayer()

    def by_frame(a: np.ndarray, dtype) -> np.ndarray:
        """(L, F, ...) -> contiguous (F, L, ...), copied in blocks of leaves (half the time of one strided copy)."""
        out = np.empty((a.shape[1], a.shape[0], *a.shape[2:]), dtype=dtype)
        for s in range(0, a.shape[0], 512):
            out[:, s: s + 512] = np.swapaxes(a[s: s + 512], 0, 1)
        return out

    quat = by_frame(layout.rotation_xyzw, np.float16)  # Vt's quath layout
    pos = by_frame(tracks.position, np.float32)
    scale = by_frame(tracks.scale, np.float32)
    vel = by_frame(tracks.velocity, np.float32)
    proto = by_frame(np.broadcast_to(tracks.species[:, None], tracks.visible.shape), np.int32)
    hidden = by_frame(~tracks.visible, bool)
    ids = np.arange(n, dtype=np.int64)
    with Sdf.ChangeBlock():
        for f in range(tracks.frames):
            time = float(f)
            layer.SetTimeSample(paths[0], time, Vt.Vec3fArray.FromNumpy(pos[f]))
            layer.SetTimeSample(paths[1], time, Vt.QuathArray.FromNumpy(quat[f]))
            layer.SetTimeSample(paths[2], time, Vt.Vec3fArray.FromNumpy(scale[f]))
            layer.SetTimeSample(paths[3], time, Vt.Vec3fArray.FromNumpy(vel[f]))
            layer.SetTimeSample(paths[4], time, Vt.IntArray.FromNumpy(proto[f]))
            layer.SetTimeSample(paths[5], time, Vt.Int64Array.FromNumpy(ids[hidden[f]]))


@quiet
def write_stage(path: str | os.PathLike, layout: ExportLayout) -> None:
    """Author an export as a USD stage at ``path`` (.usda or .usdc), atomically, in the layout's instancing form
    (``xform`` or ``pointinstancer``), with texture paths relative to the stage as the layout gives them."""
    try:
        _write_stage(Path(path), layout)
    except Tf.ErrorException as e:  # a full device, most likely: USD reports it as its own error
        raise write_failed(path, e) from None


def _write_stage(path: Path, layout: ExportLayout) -> None:
    if layout.instancing not in ("xform", "pointinstancer"):
        raise InputError(f"instancing must be one of pointinstancer, xform; got {layout.instancing!r}")
    tracks, name = layout.tracks, layout.name
    with atomic_path(path) as tmp:
        if layout.instancing == "xform":  # the leaves first, read from USD text (see _leaves_text), then the rest
            stage_layer = Sdf.Layer.CreateAnonymous(".usda")
            stage_layer.ImportFromString(_leaves_text(layout))
            # compose only what the Usd API authors next, not the thousands of leaves
            mask = Usd.StagePopulationMask([Sdf.Path(f"/World/{p}") for p in ("Looks", "Camera", "Background")])
            stage = Usd.Stage.OpenMasked(stage_layer, mask)
        else:
            stage = Usd.Stage.CreateNew(str(tmp))
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        _stage_metadata(stage, tracks, name)
        UsdGeom.Scope.Define(stage, "/World/Looks")
        looks = [(_material(stage, f"/World/Looks/{n}_front", f, cutoff=layout.cutoff),
                  _material(stage, f"/World/Looks/{n}_back", b, cutoff=layout.cutoff)) for n, (f, b) in zip(
                      layout.species, layout.textures, strict=True)]
        _camera(stage, layout)
        data = {"leafusd:name": name, "leafusd:mode": tracks.mode, "leafusd:instancing": layout.instancing}
        if layout.background is not None:
            _background(stage, tracks, *layout.background)
            data["leafusd:background"] = layout.background[0]
        stage.GetRootLayer().customLayerData = data
        if layout.instancing == "pointinstancer":
            _instancer(stage, layout, looks)
        if layout.instancing == "xform":  # into a layer of the file's own format (Save refuses text data as .usdc)
            saved = Sdf.Layer.CreateNew(str(tmp))
            saved.TransferContent(stage_layer)
            saved.Save()
        else:
            stage.GetRootLayer().Save()
        del stage


@quiet
def write_usdz(source: str | os.PathLike, path: str | os.PathLike) -> None:
    """Package a stage and its textures as an ARKit-compatible .usdz (root layer .usdc), atomically."""
    path = Path(path)
    with atomic_path(path, suffix=".usdz") as tmp:
        with held_stderr() as held:  # the ARKit packager warns about its own remapped paths: kept for a message
            try:
                ok = UsdUtils.CreateNewARKitUsdzPackage(Sdf.AssetPath(str(source)), str(tmp))
            except Tf.ErrorException as e:
                raise write_failed(path, e) from None
        if not ok:
            # the packager says only "Corrupt asset <>" when the device fills up: the free space tells
            if _free_bytes(path.parent) < max(os.path.getsize(source), tmp.stat().st_size if tmp.exists() else 0):
                raise no_space(path)
            raise InputError(f"{path}: UsdUtils could not package {source}: {held.text.strip()[-300:]}")
        fix_zip_dates(tmp)  # the packager stamps the clock's time: the same inputs must give the same bytes


def _free_bytes(folder: Path) -> int:
    stats = os.statvfs(folder)
    return stats.f_bavail * stats.f_frsize


def write_usdz_asset(path: str | os.PathLike, layout: ExportLayout) -> None:
    """An export as an ARKit .usdz: the Xform form (ARKit has no PointInstancer), written as a .usdc in a scratch
    folder inside the export folder, beside the textures it names, then packaged with them."""
    path = Path(path)
    scratch = Path(tempfile.mkdtemp(prefix=".usdz-", dir=layout.folder))
    try:
        src = scratch / f"{layout.name}.usdc"
        try:
            write_stage(src, dataclasses.replace(layout.seen_from(".."), instancing="xform"))
        except InputError as e:  # the scratch layer is part of writing the .usdz
            raise InputError(str(e).replace(str(src), str(path))) from None
        write_usdz(src, path)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
