"""USD stages of a scene's tracks (.usda, .usdc, .usdz), and their validation. The only module that imports pxr.

Stage layout
------------
``/World`` (defaultPrim; upAxis Y; metersPerUnit 1; timeCodesPerSecond = framesPerSecond = output fps; time code f
is output frame f):

- ``/World/Camera``: the scene's camera, at ``(0, height, 0)`` looking along -Z.
- ``/World/Background``: the plate as an unlit-looking textured card behind the deepest layer (also named in the
  layer's customLayerData as ``leafusd:background``).
- ``/World/Looks/<species>_front``, ``_back``: UsdPreviewSurface materials whose UsdUVTexture's alpha drives
  opacity, with ``opacityThreshold`` 0.5 for cut-outs. Textures sit beside the stage under ``textures/``.
- Xform form: ``/World/Leaves/leaf_NNNN`` Xforms with time-sampled ``translate`` (float3), ``orient`` (quatd: USD
  evaluates a quatf near identity through acos of its float real part, up to 3e-4 rad off) and ``scale`` (float3) at
  every output frame and time-sampled ``visibility`` (hidden before the leaf appears and after it is removed);
  children ``leaf_NNNN_front`` and ``leaf_NNNN_back`` card meshes, single-sided; in sprite mode both face the camera
  and ``visibility`` swaps them, in tilt mode they are back to back and the card turns over. Blender's USD importer
  ignores ``visibility``, so each hide is also a zero scale: the leaf's ``scale`` is zero while it is hidden, and
  each side mesh has a ``xformOp:scale:side`` of 1 or 0. Both change as steps (two samples ``STEP`` apart). Per-leaf
  metadata: ``leafusd:layer``, ``leafusd:depthCoefficient``, ``leafusd:species``, ``leafusd:appearFrame``,
  ``leafusd:patterns``.
- PointInstancer form: ``/World/Leaves/instancer`` with time-sampled ``positions``, ``orientations`` (quath),
  ``scales``, ``protoIndices`` (species x side), ``invisibleIds`` and ``velocities``; ``ids`` are the leaf numbers.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..scene import card_geometry

try:
    from pxr import Ar, Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, UsdUtils, UsdValidation, Vt
except ImportError:  # pragma: no cover - usd-core is a dependency
    raise ImportError("USD export needs usd-core: pip install usd-core") from None

from . import usdtext
from .jsonio import atomic_path

#: ``auto`` instancing picks the PointInstancer above this many leaves.
AUTO_POINTINSTANCER = 2000
#: A show/hide step is authored as two samples this many frames apart, so it does not fade over a frame.
STEP = 1e-3

OPACITY_THRESHOLD = 0.5
FOCAL_MM = 35.0


def _mesh(stage: Usd.Stage, path: str, length: float, width: float, *, facing_back: bool = False) -> UsdGeom.Mesh:
    """The card of :func:`card_geometry` as a UsdGeom.Mesh at ``path``."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    pts, st, normal = card_geometry(length, width, facing_back=facing_back)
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


def _material(stage: Usd.Stage, path: str, texture: str, *, cutout: bool) -> UsdShade.Material:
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
    if cutout:
        alpha = tex.CreateOutput("a", Sdf.ValueTypeNames.Float)
        shader.CreateInput("opacity", Sdf.ValueTypeNames.Float).ConnectToSource(alpha)
        shader.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(OPACITY_THRESHOLD)
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return material


def _bind(prim: Usd.Prim, material: UsdShade.Material) -> None:
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material)


def _camera(stage: Usd.Stage, tracks) -> None:
    cam = UsdGeom.Camera.Define(stage, "/World/Camera")
    fov, aspect = tracks.camera["fov"], tracks.camera["aspect"]
    vertical = 2.0 * FOCAL_MM * np.tan(np.radians(fov) / 2.0)
    cam.CreateFocalLengthAttr(FOCAL_MM)
    cam.CreateVerticalApertureAttr(float(vertical))
    cam.CreateHorizontalApertureAttr(float(vertical * aspect))
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 1000.0))
    cam.CreateProjectionAttr(UsdGeom.Tokens.perspective)
    UsdGeom.Xformable(cam).AddTranslateOp().Set(Gf.Vec3d(*tracks.camera["position"]))


def _background(stage: Usd.Stage, tracks, texture: str, aspect_image: float) -> None:
    centre, w, h = tracks.background_card(aspect_image)
    xf = UsdGeom.Xform.Define(stage, "/World/Background")
    xf.AddTranslateOp().Set(Gf.Vec3d(*centre.tolist()))
    mesh = _mesh(stage, "/World/Background/plate", w, h)
    _bind(mesh.GetPrim(), _material(stage, "/World/Looks/background", texture, cutout=False))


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


INHERITED, INVISIBLE, ONE, ZERO = '"inherited"', '"invisible"', "(1, 1, 1)", "(0, 0, 0)"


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


def _card_mesh(name: str, body: str, side: tuple[bool, list[int]] | None) -> str:
    """A leaf's card mesh child; ``side`` (sprite mode: shown at frame 0, and the frames where that flips) is
    where it shows, as visibility and a step scale."""
    lines = [f'def Mesh "{name}" (\nprepend apiSchemas = ["MaterialBindingAPI"]\n)\n{{', body]
    if side is not None:
        lines += [f"token visibility.timeSamples = {{\n{_step_entries(*side, INHERITED, INVISIBLE, hold=True)}\n}}",
                  f"float3 xformOp:scale:side.timeSamples = {{\n{_step_entries(*side, ONE, ZERO, hold=False)}\n}}",
                  'uniform token[] xformOpOrder = ["xformOp:scale:side"]']
    return "\n".join(lines) + "\n}"


def _leaves_text(tracks, species: list[str]) -> str:
    """``/World/Leaves`` of the Xform form as USD text: each leaf Xform with its metadata, its time-sampled
    translate, orient, scale and visibility, and its two card meshes."""
    sprite_mode = tracks.mode == "sprite"
    scale = tracks.exported_scale().astype(np.float32)
    translate = usdtext.frame_samples(tracks.position.astype(np.float32))
    # quatd, not quatf: USD turns an orient into a matrix through acos(real part), which a float32 real part
    # near 1 leaves up to 3e-4 rad off for small rotations; (w, x, y, z), as USD text spells quaternions
    orient = usdtext.frame_samples(tracks.orientation)
    scales = usdtext.frame_samples(scale)
    cards = [(_card_text(card_geometry(length, width), f"/World/Looks/{name}_front"),
              _card_text(card_geometry(length, width, facing_back=not sprite_mode), f"/World/Looks/{name}_back"))
             for (length, width), name in zip(tracks.card, species, strict=True)]
    visible, front = tracks.visible, tracks.front
    visible_changes, front_changes = _changes(visible), _changes(front)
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
            _card_mesh(f"{leaf}_front", cards[k][0], (front[i, 0], front_changes[i]) if sprite_mode else None),
            _card_mesh(f"{leaf}_back", cards[k][1], (not front[i, 0], front_changes[i]) if sprite_mode else None),
            "}",
        ]
    parts.append("}\n}\n")
    return "\n".join(parts)


def _instancer(stage: Usd.Stage, tracks, species: list[str], looks: list[tuple]) -> None:
    UsdGeom.Scope.Define(stage, "/World/Leaves")
    inst = UsdGeom.PointInstancer.Define(stage, "/World/Leaves/instancer")
    protos = UsdGeom.Scope.Define(stage, "/World/Leaves/instancer/Prototypes")
    targets = []
    sprite_mode = tracks.mode == "sprite"
    for k, name in enumerate(species):
        length, width = tracks.card[k]
        if sprite_mode:  # one prototype per side: protoIndices swap them
            for side, back in (("front", False), ("back", True)):
                m = _mesh(stage, f"{protos.GetPath()}/{name}_{side}", length, width)
                _bind(m.GetPrim(), looks[k][int(back)])
                targets.append(m.GetPath())
        else:  # tilt mode: the card turns over, both sides in one prototype
            xf = UsdGeom.Xform.Define(stage, f"{protos.GetPath()}/{name}")
            for side, back in (("front", False), ("back", True)):
                m = _mesh(stage, f"{xf.GetPath()}/{name}_{side}", length, width, facing_back=back)
                _bind(m.GetPrim(), looks[k][int(back)])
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

    quat = by_frame(tracks.orientation[..., [1, 2, 3, 0]], np.float16)  # (x, y, z, w): Vt's quath layout
    pos = by_frame(tracks.position, np.float32)
    scale = by_frame(tracks.scale, np.float32)
    vel = by_frame(tracks.velocity, np.float32)
    side = np.where(tracks.front, 0, 1) if sprite_mode else np.zeros(tracks.front.shape, dtype=np.int64)
    proto = by_frame(tracks.species[:, None] * (2 if sprite_mode else 1) + side, np.int32)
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


def write_stage(
    path: str | os.PathLike, tracks, *, species: list[str], textures: list[tuple[str, str]],
    background: tuple[str, float] | None = None, instancing: str = "xform", name: str = "leaffall",
) -> None:
    """Author the tracks as a USD stage at ``path`` (.usda or .usdc), atomically.

    Parameters
    ----------
    species : names, one per species index of the tracks
    textures : (front, back) texture paths relative to the stage, one pair per species
    background : (texture path relative to the stage, width / height of the image), or None
    instancing : "xform" or "pointinstancer"
    """
    path = Path(path)
    if instancing not in ("xform", "pointinstancer"):
        raise InputError(f"--instancing must be one of auto, pointinstancer, xform; got {instancing!r}")
    with atomic_path(path) as tmp:
        if instancing == "xform":  # the leaves first, read from USD text (see _leaves_text), then the rest
            layer = Sdf.Layer.CreateAnonymous(".usda")
            layer.ImportFromString(_leaves_text(tracks, species))
            # compose only what the Usd API authors next, not the thousands of leaves
            mask = Usd.StagePopulationMask([Sdf.Path(f"/World/{p}") for p in ("Looks", "Camera", "Background")])
            stage = Usd.Stage.OpenMasked(layer, mask)
        else:
            stage = Usd.Stage.CreateNew(str(tmp))
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        _stage_metadata(stage, tracks, name)
        UsdGeom.Scope.Define(stage, "/World/Looks")
        looks = [(_material(stage, f"/World/Looks/{n}_front", f, cutout=True),
                  _material(stage, f"/World/Looks/{n}_back", b, cutout=True)) for n, (f, b) in zip(
                      species, textures, strict=True)]
        _camera(stage, tracks)
        data = {"leafusd:name": name, "leafusd:mode": tracks.mode, "leafusd:instancing": instancing}
        if background is not None:
            _background(stage, tracks, background[0], background[1])
            data["leafusd:background"] = background[0]
        stage.GetRootLayer().customLayerData = data
        if instancing == "pointinstancer":
            _instancer(stage, tracks, species, looks)
        if instancing == "xform":  # into a layer of the file's own format (Save refuses text data as .usdc)
            saved = Sdf.Layer.CreateNew(str(tmp))
            saved.TransferContent(layer)
            saved.Save()
        else:
            stage.GetRootLayer().Save()
        del stage


class _QuietStderr:
    """Hold back what USD's C++ code prints on stderr (the ARKit packager warns about its own remapped paths);
    ``text`` keeps it for an error message."""

    def __enter__(self):
        self._file = tempfile.TemporaryFile(mode="w+b")
        self._saved = os.dup(2)
        os.dup2(self._file.fileno(), 2)
        return self

    def __exit__(self, *exc):
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._file.seek(0)
        self.text = self._file.read().decode(errors="replace")
        self._file.close()
        return False


def write_usdz(source: str | os.PathLike, path: str | os.PathLike) -> None:
    """Package a stage and its textures as an ARKit-compatible .usdz (root layer .usdc), atomically."""
    path = Path(path)
    with atomic_path(path, suffix=".usdz") as tmp:
        with _QuietStderr() as quiet:
            ok = UsdUtils.CreateNewARKitUsdzPackage(Sdf.AssetPath(str(source)), str(tmp))
        if not ok:
            raise InputError(f"{path}: UsdUtils could not package {source}: {quiet.text.strip()}")


# ---------------------------------------------------------------------------------------------- validation
def validate(path: str | os.PathLike, *, usdz: bool | None = None) -> list[str]:
    """Run every UsdValidation validator that loads; return the errors (warnings are not errors).

    A .usdz also gets the package validators (keyword ``UsdzValidators``: root layer, file types, encapsulation),
    the checks ARKit's packaging rules make. Each finding is ``"<validator>: <message> (<site>)"``.
    """
    usdz = str(path).lower().endswith(".usdz") if usdz is None else usdz
    registry = UsdValidation.ValidationRegistry()
    names = [m.name for m in registry.GetAllValidatorMetadata()
             if usdz or "UsdzValidators" not in list(m.GetKeywords())]
    validators = registry.GetOrLoadValidatorsByName(names)
    try:
        stage = open_stage(path)
    except InputError as e:
        return [str(e)]
    errors = UsdValidation.ValidationContext(list(validators)).Validate(stage)
    found = [f"{path}: USD cannot resolve the asset {a!r}" for a in _unresolved_assets(stage)]
    for e in errors:
        if e.GetType() == UsdValidation.ValidationErrorType.Error:
            sites = "; ".join(str(s.GetPrim().GetPath()) if s.IsPrim() else str(s.GetLayer().identifier)
                              for s in e.GetSites()) if e.GetSites() else ""
            validator = e.GetValidator()
            vname = validator.GetMetadata().name if validator else e.GetName()
            found.append(f"{vname}: {e.GetMessage()}" + (f" ({sites})" if sites else ""))
    return found


def validator_count(*, usdz: bool) -> int:
    registry = UsdValidation.ValidationRegistry()
    return sum(1 for m in registry.GetAllValidatorMetadata() if usdz or "UsdzValidators" not in list(m.GetKeywords()))


def open_stage(path: str | os.PathLike) -> Usd.Stage:
    """Open a stage, turning USD's errors (a corrupt crate, bad text) into an InputError that names the file."""
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as e:
        detail = " ".join(str(e).split())
        raise InputError(f"{path}: USD cannot open the file ({detail[-300:]})") from None
    if stage is None:
        raise InputError(f"{path}: USD cannot open the file")
    return stage


def _unresolved_assets(stage: Usd.Stage) -> list[str]:
    """Texture (asset-valued) inputs whose file USD's resolver cannot find."""
    missing = []
    for prim in stage.Traverse():
        for attr in prim.GetAttributes():
            if attr.GetTypeName() == Sdf.ValueTypeNames.Asset:
                value = attr.Get()
                if value and value.path and not value.resolvedPath:
                    missing.append(value.path)
    return missing


# ---------------------------------------------------------------------------------------------- reading back
def read_leaf_transforms(path: str | os.PathLike, leaf_ids: list[str], frames: np.ndarray) -> np.ndarray:
    """World matrices (row-vector convention, as USD) of leaves at (fractional) time codes: (L, F, 4, 4)."""
    stage = open_stage(path)
    out = np.empty((len(leaf_ids), len(frames), 4, 4))
    for j, f in enumerate(frames):
        cache = UsdGeom.XformCache(Usd.TimeCode(float(f)))
        for i, leaf in enumerate(leaf_ids):
            prim = stage.GetPrimAtPath(f"/World/Leaves/{leaf}")
            out[i, j] = np.array(cache.GetLocalToWorldTransform(prim))
    return out


def _texture_of(prim: Usd.Prim) -> tuple[str | None, float | None, tuple | None]:
    """The bound material's texture file (resolved), its opacity threshold (None: opaque) and its constant
    diffuse colour when it has no texture."""
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    if not material:
        return None, None, None
    surface = material.ComputeSurfaceSource()[0]
    if not surface:
        return None, None, None
    file, threshold, colour = None, None, None
    diffuse = surface.GetInput("diffuseColor")
    if diffuse:
        source = diffuse.GetConnectedSource()
        if source and source[0]:
            tex = UsdShade.Shader(source[0].GetPrim())
            f = tex.GetInput("file")
            if f and f.Get() is not None:
                asset = f.Get()
                file = asset.resolvedPath or asset.path
                if not asset.resolvedPath:
                    raise InputError(f"{prim.GetStage().GetRootLayer().identifier}: the texture {asset.path!r} of "
                                     f"{prim.GetPath()} cannot be found")
        elif diffuse.Get() is not None:
            colour = tuple(diffuse.Get())
    opacity = surface.GetInput("opacity")
    if opacity and (opacity.HasConnectedSource() or (opacity.Get() is not None and opacity.Get() < 1)):
        thr = surface.GetInput("opacityThreshold")
        threshold = float(thr.Get()) if thr and thr.Get() is not None and thr.Get() > 0 else 0.5
    return file, threshold, colour


def _mesh_card_geometry(mesh: UsdGeom.Mesh, time) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """points (n, 3), uv (n, 2) in image space (v down) and triangles (t, 3) of a mesh; face-varying UVs are
    split per corner."""
    points = np.array(mesh.GetPointsAttr().Get(time) or [], dtype=np.float64).reshape(-1, 3)
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get(time) or [], dtype=np.int64)
    indices = np.array(mesh.GetFaceVertexIndicesAttr().Get(time) or [], dtype=np.int64)
    st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    uv = np.zeros((len(points), 2))
    if st and st.HasValue():
        values = np.array(st.ComputeFlattened(time), dtype=np.float64).reshape(-1, 2)
        if st.GetInterpolation() == UsdGeom.Tokens.faceVarying and len(values) == len(indices):
            points, uv, indices = points[indices], values, np.arange(len(indices))
        elif len(values) == len(points):
            uv = values
    uv = np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])  # USD's v runs up the image
    faces, start = [], 0
    for c in counts:  # fans
        faces += [[indices[start], indices[start + j], indices[start + j + 1]] for j in range(1, c - 1)]
        start += c
    return points, uv, np.array(faces, dtype=np.int64).reshape(-1, 3)


def _read_texture(resolved: str) -> np.ndarray:
    """A texture by its resolved path, a file or a file inside a .usdz (``pkg.usdz[inner.png]``): RGBA uint8."""
    from . import image

    asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
    if not asset:
        raise InputError(f"{resolved}: cannot read the texture (missing)")
    return image.decode_rgba(asset.GetBuffer(), resolved)


def read_render_scene(path: str | os.PathLike):
    """A stage as a :class:`leafusd.compositor.RenderScene`: every mesh (and every PointInstancer instance of a
    prototype mesh) as a textured card, with its world matrix and visibility at each time code from the start to
    the end, through pxr's xform cache; the first camera."""
    from ..compositor import Camera, Card, RenderScene, default_camera

    path = Path(path)
    stage = open_stage(path)
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    if not stage.HasAuthoredTimeCodeRange():
        start, end = 0.0, 0.0
    frames = int(round(end - start)) + 1
    times = [Usd.TimeCode(start + f) for f in range(frames)]
    caches = [UsdGeom.XformCache(t) for t in times]
    textures: dict[str, np.ndarray] = {}

    def texture(prim):
        file, threshold, colour = _texture_of(prim)
        if file is None:
            rgb = np.clip(np.array(colour or (1.0, 1.0, 1.0)) * 255, 0, 255).astype(np.uint8)
            return np.concatenate([rgb, [255]]).astype(np.uint8).reshape(1, 1, 4), threshold
        if file not in textures:
            textures[file] = _read_texture(file)
        return textures[file], threshold

    cards = []
    instancers = []
    it = iter(Usd.PrimRange(stage.GetPseudoRoot()))
    for prim in it:
        if prim.IsA(UsdGeom.PointInstancer):
            instancers.append(UsdGeom.PointInstancer(prim))
            it.PruneChildren()  # prototypes are drawn only as instances
            continue
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        points, uv, faces = _mesh_card_geometry(mesh, Usd.TimeCode.Default())
        if not len(faces):
            continue
        tex, threshold = texture(prim)
        img = UsdGeom.Imageable(prim)
        world = np.array([np.array(c.GetLocalToWorldTransform(prim)).T for c in caches])
        visible = np.array([img.ComputeVisibility(t) != UsdGeom.Tokens.invisible for t in times])
        cards.append(Card(name=prim.GetName(), points=points, uv=uv, faces=faces, texture=tex, cutoff=threshold,
                          world=world, visible=visible))
    for inst in instancers:
        targets = inst.GetPrototypesRel().GetTargets()
        protos = []  # per prototype: its meshes (local-to-prototype matrix, card geometry, texture)
        for target in targets:
            root = stage.GetPrimAtPath(target)
            meshes = []
            for p in Usd.PrimRange(root):
                if p.IsA(UsdGeom.Mesh):
                    rel = np.array(UsdGeom.XformCache().ComputeRelativeTransform(p, root)[0]).T if p != root \
                        else np.eye(4)
                    meshes.append((p.GetName(), rel, _mesh_card_geometry(UsdGeom.Mesh(p), Usd.TimeCode.Default()),
                                   texture(p)))
            protos.append(meshes)
        parent = np.array([np.array(c.GetLocalToWorldTransform(inst.GetPrim())).T for c in caches])  # (F, 4, 4)
        # every instance's transform at every frame, as column-vector matrices: (F, I, 4, 4)
        xforms = np.array([np.array(inst.ComputeInstanceTransformsAtTime(
            t, t, UsdGeom.PointInstancer.IncludeProtoXform, UsdGeom.PointInstancer.IgnoreMask)) for t in times])
        xforms = parent[:, None] @ np.swapaxes(xforms, -1, -2)
        proto_index = np.array([np.array(inst.GetProtoIndicesAttr().Get(t)) for t in times])  # (F, I)
        count = proto_index.shape[1] if frames else 0
        ids_attr, invisible_attr = inst.GetIdsAttr(), inst.GetInvisibleIdsAttr()
        shown = np.ones((frames, count), bool)  # not in invisibleIds
        for f, t in enumerate(times):
            hidden = np.array(invisible_attr.Get(t) or [], dtype=np.int64)
            if hidden.size:
                ids = np.array(ids_attr.Get(t)) if ids_attr.HasValue() else np.arange(count)
                shown[f] = ~np.isin(ids, hidden)
        for i in range(count):
            for pidx in np.unique(proto_index[:, i]).tolist():
                visible = (proto_index[:, i] == pidx) & shown[:, i]
                for name, rel, (points, uv, faces), (tex, threshold) in protos[pidx]:
                    cards.append(Card(name=f"{inst.GetPrim().GetName()}_{i}_{name}", points=points, uv=uv,
                                      faces=faces, texture=tex, cutoff=threshold, world=xforms[:, i] @ rel,
                                      visible=visible))
    if not cards:
        raise InputError(f"{path}: the stage has no mesh to draw")
    camera = None
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Camera):
            gf = UsdGeom.Camera(prim).GetCamera(times[0])
            m = np.array(gf.transform).T
            m[:3, :3] /= np.linalg.norm(m[:3, :3], axis=0)
            camera = Camera(world=m, fov=float(gf.GetFieldOfView(Gf.Camera.FOVVertical)), aspect=float(gf.aspectRatio),
                            near=float(gf.clippingRange.min))
            break
    if camera is None:
        camera = default_camera(cards)
    data = stage.GetRootLayer().customLayerData
    return RenderScene(name=str(data.get("leafusd:name", path.stem)), fps=float(stage.GetTimeCodesPerSecond()),
                       frames=frames, cards=cards, camera=camera, source=str(path))
