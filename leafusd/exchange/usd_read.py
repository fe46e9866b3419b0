"""Reading USD stages back (.usda, .usdc, .usdz, .usd) into the renderer-neutral
:class:`~leafusd.renderscene.RenderScene`, through pxr's own composition and xform cache."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

try:
    from pxr import Ar, Gf, Tf, Usd, UsdGeom, UsdShade, UsdUtils
except ImportError:  # pragma: no cover - usd-core is a dependency
    raise ImportError("reading USD needs usd-core: pip install usd-core") from None

from ..errors import InputError
from ..files import image
from ..files.confine import outside
from ..files.kind import check_input, special_kind
from ..renderscene import BLEND_CUTOFF, MAX_FPS, Camera, Card, RenderScene, SceneBuilder, camera_at, flat_texture
from .usd_diagnostics import problem, quiet

_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]{1,}:")  # a URI (not a drive letter): not a file to look at

#: Bytes the reader holds a time code of the stage: its Usd.TimeCode and the UsdGeom.XformCache at it (1.9 KB
#: measured), kept for every card's matrices, and a card's visibility and checks at it: 2.8 KB in all, measured
#: on a stage of 200,000 time codes (`bench/memory_estimates.py`).
FRAME_BYTES = 3 * 1024
#: Bytes an instance of a PointInstancer takes a frame while its cards are built (besides its cards' own): pxr's
#: transform, the same after the parent's, its prototype index and whether it is shown.
INSTANCE_BYTES_PER_FRAME = 2 * 16 * 8 + 8 + 1

#: Suffixes of the files a stage composes as layers.
LAYERS = (".usd", ".usda", ".usdc", ".usdz")


@quiet
def outside_references(path: str | os.PathLike) -> list[str]:
    """Every sublayer, reference, payload and asset path of a stage (its root layer and the layers inside its folder
    that it composes) that does not name a file inside the root layer's folder, each as ``"<layer>: <path>
    (<why>)"``. Layers are read one at a time without composing, and none outside the folder is opened."""
    outside_folder, not_files = _walk(path, enter_outside=False)
    return not_files + outside_folder


@quiet
def not_files(path: str | os.PathLike, *, enter_outside: bool = False) -> list[str]:
    """What a stage (or a layer it composes) names that is a FIFO, a socket or a device, each as ``"<layer>:
    <path> (it is a FIFO, not a file)"``: composing would wait on it for ever, or read without end. Layers outside
    the root's folder are looked into only with ``enter_outside``."""
    return _walk(path, enter_outside=enter_outside)[1]


def _walk(path: str | os.PathLike, *, enter_outside: bool) -> tuple[list[str], list[str]]:
    """The references of a stage's layers that lead outside the root's folder, and those that name no file (see
    :func:`outside_references`, :func:`not_files`). Nothing that is no file is ever opened."""
    outside_folder, irregular, seen, todo = [], [], set(), [Path(path).resolve()]
    if (kind := special_kind(path)) is not None:
        return [], [f"{path} (it is {kind}, not a file)"]
    while todo:
        layer = todo.pop()
        if layer in seen or (seen and not layer.is_file()):  # a missing layer names nothing; composing says so
            continue
        seen.add(layer)
        packaged = layer.suffix.lower() == ".usdz"
        try:
            subs, refs, payloads = UsdUtils.ExtractExternalReferences(str(layer))
        except Tf.ErrorException as e:
            raise InputError(f"{layer}: USD cannot open the file ({problem(e)})") from None
        composed = {*subs, *payloads}  # layers, as is a reference to a file with a layer's suffix
        for ref in [*subs, *refs, *payloads]:
            if not ref:
                continue
            if packaged:  # inside a .usdz, paths are the package's own files
                why = None if not (os.path.isabs(ref) or ".." in Path(ref).parts or ":" in ref) else \
                    "it leaves the package"
            elif not _SCHEME.match(ref) and (kind := special_kind(layer.parent / ref)) is not None:
                irregular.append(f"{layer}: {ref} (it is {kind}, not a file)")
                continue
            else:  # only layers inside the folder are visited, so inside this layer's folder is inside the root's
                why = None if enter_outside and not _SCHEME.match(ref) else outside(layer.parent, ref)
            if why is not None:
                outside_folder.append(f"{layer}: {ref} ({why})")
            elif not packaged and (ref in composed or Path(ref).suffix.lower() in LAYERS):
                todo.append((layer.parent / ref).resolve())
    return outside_folder, irregular


@quiet
def open_stage(path: str | os.PathLike, *, allow_outside: bool = True) -> Usd.Stage:
    """Open a stage, turning USD's errors (a corrupt crate, bad text) into an InputError that names the file.

    Without ``allow_outside``, a stage that names any file outside its folder (:func:`outside_references`) is
    refused before USD composes it."""
    check_input(path)
    outside_folder, irregular = _walk(path, enter_outside=allow_outside)
    if irregular:
        raise InputError(f"{path}: composes what is not a file, which no reader opens: {_shown(irregular)}")
    if outside_folder:
        shown = _shown(outside_folder)
        raise InputError(f"{path}: names files outside its folder, which a reader does not open unless allowed "
                         f"(allow_outside=True): {shown}", parameter="allow_outside")
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as e:
        raise InputError(f"{path}: USD cannot open the file ({problem(e)})") from None
    if stage is None:
        raise InputError(f"{path}: USD cannot open the file")
    return stage


def _shown(found: list[str]) -> str:
    return "; ".join(found[:5]) + (f"; and {len(found) - 5} more" if len(found) > 5 else "")


@quiet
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
        threshold = float(thr.Get()) if thr and thr.Get() is not None and thr.Get() > 0 else BLEND_CUTOFF
    return file, threshold, colour


def _mesh_card_geometry(mesh: UsdGeom.Mesh, time, scene: SceneBuilder | None = None,
                        copies: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """points (n, 3), uv (n, 2) in image space (v down) and triangles (t, 3) of a mesh; face-varying UVs are
    split per corner. Its triangles, drawn ``copies`` times, are counted in ``scene`` (refused past its bound)
    before its points and indices are read."""
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get(time) or [], dtype=np.int64)
    if scene is not None and not (len(counts) == 1 and counts[0] == 4):  # a quad is warped whole, not by triangle
        # every face is a triangle at least, a face of n corners n - 2: counted before more is read
        where = f"{mesh.GetPrim().GetStage().GetRootLayer().realPath}: {mesh.GetPath()}"
        scene.add_triangles(max(len(counts), int(np.maximum(counts - 2, 1).sum())) * copies, where=where)
    points = np.array(mesh.GetPointsAttr().Get(time) or [], dtype=np.float64).reshape(-1, 3)
    indices = np.array(mesh.GetFaceVertexIndicesAttr().Get(time) or [], dtype=np.int64)
    _check_faces(mesh, counts, indices, len(points))
    st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    uv = np.zeros((len(points), 2))
    if st and st.HasValue():
        values = np.array(st.ComputeFlattened(time), dtype=np.float64).reshape(-1, 2)
        if st.GetInterpolation() == UsdGeom.Tokens.faceVarying and len(values) == len(indices):
            points, uv, indices = points[indices], values, np.arange(len(indices))
        elif len(values) == len(points):
            uv = values
    uv = np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])  # USD's v runs up the image
    return points, uv, _fans(counts, indices)


def _fans(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """The triangles (t, 3) int64 of faces of ``counts`` corners whose corners are ``indices`` in turn: each face
    a fan from its first corner (0-1-2, 0-2-3, ...)."""
    starts = np.cumsum(counts) - counts
    per_face = np.maximum(counts - 2, 0)
    first = np.repeat(starts, per_face)  # the fan's first corner, once for each of its triangles
    j = np.arange(int(per_face.sum())) - np.repeat(np.cumsum(per_face) - per_face, per_face) + 1
    return np.stack([indices[first], indices[first + j], indices[first + j + 1]], axis=1).reshape(-1, 3)


def _check_faces(mesh: UsdGeom.Mesh, counts: np.ndarray, indices: np.ndarray, points: int) -> None:
    """Refuse (naming the prim) faces that point past the mesh's data: every face of 3 or more corners, the
    corners adding up to the indices, each index one of the points."""
    where = f"{mesh.GetPrim().GetStage().GetRootLayer().realPath}: {mesh.GetPath()}"
    if len(counts) and counts.min() < 3:
        raise InputError(f"{where}: faceVertexCounts holds a face of {int(counts.min())} corners; a face has 3 or more")
    if int(counts.sum()) != len(indices):
        raise InputError(f"{where}: faceVertexCounts adds up to {int(counts.sum())} corners, but faceVertexIndices "
                         f"holds {len(indices)}")
    if len(indices) and (indices.min() < 0 or indices.max() >= points):
        bad = int(indices[(indices < 0) | (indices >= points)][0])
        raise InputError(f"{where}: faceVertexIndices holds {bad}, past its {points} points")


def _read_texture(resolved: str) -> np.ndarray:
    """A texture by its resolved path, a file or a file inside a .usdz (``pkg.usdz[inner.png]``): RGBA uint8."""
    asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
    if not asset:
        raise InputError(f"{resolved}: cannot read the texture (missing)")
    return image.decode_rgba(asset.GetBuffer(), resolved)


@quiet
def read_render_scene(path: str | os.PathLike, *, allow_outside: bool = False) -> RenderScene:
    """A stage as a :class:`~leafusd.renderscene.RenderScene`: every mesh (and every PointInstancer instance of a
    prototype mesh) as a textured card, with its world matrix and visibility at each time code from the start to
    the end, through pxr's xform cache; the first camera. A stage that names files outside its folder is refused
    unless ``allow_outside``."""
    path = Path(path)
    stage = open_stage(path, allow_outside=allow_outside)
    if problems := [str(e) for e in stage.GetCompositionErrors()]:  # USD draws what it could; a render must not
        more = f"; and {len(problems) - 3} more" if len(problems) > 3 else ""
        raise InputError(f"{path}: USD cannot compose the stage: {'; '.join(problems[:3])}{more}")
    scene = SceneBuilder(path, kind="stage")
    times = _time_codes(stage, scene)
    caches = [UsdGeom.XformCache(t) for t in times]
    for inst in _add_meshes(stage, scene, times, caches):
        _add_instances(stage, scene, inst, times, caches)
    scene.camera = _first_camera(stage, times[0])
    data = stage.GetRootLayer().customLayerData
    return scene.finish(name=str(data.get("leafusd:name", path.stem)), fps=float(stage.GetTimeCodesPerSecond()),
                        frames=len(times))


def _time_codes(stage: Usd.Stage, scene: SceneBuilder) -> list[Usd.TimeCode]:
    """The stage's time codes from its start to its end, one a frame (time code 0 alone without a range)."""
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    if not stage.HasAuthoredTimeCodeRange():
        start, end = 0.0, 0.0
    if not (np.isfinite(start) and np.isfinite(end)) or end < start:
        raise InputError(f"{scene.path}: the stage's time codes run from {start} to {end}; the end must not come "
                         "before the start")
    rate = stage.GetTimeCodesPerSecond()
    if not (np.isfinite(rate) and 0 < rate <= MAX_FPS):
        raise InputError(f"{scene.path}: timeCodesPerSecond is {rate:g}; it must be above 0 and at most {MAX_FPS} "
                         "(a frame rate)")
    frames = scene.check_frames(int(round(end - start)) + 1)
    scene.refuse_oversized_matrices(frames, cards=0, per_frame=FRAME_BYTES)  # before a time code is made
    return [Usd.TimeCode(start + f) for f in range(frames)]


def _world_matrices(caches: list[UsdGeom.XformCache], prim: Usd.Prim) -> np.ndarray:
    """A prim's world matrix at each cache's time, as column-vector matrices: (F, 4, 4)."""
    world = np.empty((len(caches), 4, 4))
    for f, c in enumerate(caches):  # into place: a list of the frames' arrays took 8 times their bytes
        world[f] = c.GetLocalToWorldTransform(prim)
    return world.transpose(0, 2, 1)


def _material(scene: SceneBuilder, prim: Usd.Prim) -> tuple[np.ndarray, float | None]:
    """The texture (RGBA uint8, each file decoded once, else a flat colour) and opacity threshold (None: opaque)
    of a prim's bound material."""
    file, threshold, colour = _texture_of(prim)
    if file is None:
        return flat_texture(colour), threshold
    return scene.texture(file, lambda: _read_texture(file)), threshold


def _add_meshes(stage: Usd.Stage, scene: SceneBuilder, times: list[Usd.TimeCode],
                caches: list[UsdGeom.XformCache]) -> list[UsdGeom.PointInstancer]:
    """A card for every mesh of the stage outside a PointInstancer, with its world matrix and visibility at each
    time. Returns the PointInstancers, whose prototypes are drawn only as instances."""
    instancers = []
    it = iter(Usd.PrimRange(stage.GetPseudoRoot()))
    for prim in it:
        if prim.IsA(UsdGeom.PointInstancer):
            instancers.append(UsdGeom.PointInstancer(prim))
            it.PruneChildren()  # prototypes are drawn only as instances
            continue
        if not prim.IsA(UsdGeom.Mesh):
            continue
        points, uv, faces = _mesh_card_geometry(UsdGeom.Mesh(prim), Usd.TimeCode.Default(), scene)
        if not len(faces):
            continue
        tex, threshold = _material(scene, prim)
        img = UsdGeom.Imageable(prim)
        scene.refuse_oversized_matrices(len(times), cards=len(scene.cards) + 1, per_frame=FRAME_BYTES)
        world = _world_matrices(caches, prim)
        visible = np.array([img.ComputeVisibility(t) != UsdGeom.Tokens.invisible for t in times])
        scene.cards.append(Card(name=prim.GetName(), points=points, uv=uv, faces=faces, texture=tex,
                                cutoff=threshold, world=world, visible=visible))
    return instancers


def _prototypes(stage: Usd.Stage, scene: SceneBuilder, inst: UsdGeom.PointInstancer,
                count: int) -> list[list[tuple]]:
    """Per prototype of ``inst``: its meshes, each as (name, local-to-prototype matrix, card geometry, (texture,
    threshold)). Each mesh's triangles are counted ``count`` times (the instances) before they are read."""
    protos = []
    for target in inst.GetPrototypesRel().GetTargets():
        root = stage.GetPrimAtPath(target)
        meshes = []
        for p in Usd.PrimRange(root):
            if p.IsA(UsdGeom.Mesh):
                rel = np.array(UsdGeom.XformCache().ComputeRelativeTransform(p, root)[0]).T if p != root \
                    else np.eye(4)
                meshes.append((p.GetName(), rel, _mesh_card_geometry(UsdGeom.Mesh(p), Usd.TimeCode.Default(),
                                                                     scene, count),
                               _material(scene, p)))
        protos.append(meshes)
    return protos


def _instances_shown(inst: UsdGeom.PointInstancer, times: list[Usd.TimeCode], count: int) -> np.ndarray:
    """Which of the ``count`` instances are not in ``invisibleIds``, at each time: (F, count) bool."""
    ids_attr, invisible_attr = inst.GetIdsAttr(), inst.GetInvisibleIdsAttr()
    shown = np.ones((len(times), count), bool)
    for f, t in enumerate(times):
        hidden = np.array(invisible_attr.Get(t) or [], dtype=np.int64)
        if hidden.size:
            ids = np.array(ids_attr.Get(t)) if ids_attr.HasValue() else np.arange(count)
            shown[f] = ~np.isin(ids, hidden)
    return shown


def _add_instances(stage: Usd.Stage, scene: SceneBuilder, inst: UsdGeom.PointInstancer, times: list[Usd.TimeCode],
                   caches: list[UsdGeom.XformCache]) -> None:
    """A card for every mesh of every instance of a PointInstancer, with its world matrix at each time, visible
    while the instance shows that prototype."""
    frames = len(times)
    # the instances, counted before any transform is: the most at any time, with the meshes of a prototype
    indices = inst.GetProtoIndicesAttr()
    count = max(len(indices.Get(t) or []) for t in [Usd.TimeCode.Default(), *indices.GetTimeSamples()])
    meshes = max([sum(1 for p in Usd.PrimRange(stage.GetPrimAtPath(target)) if p.IsA(UsdGeom.Mesh))
                  for target in inst.GetPrototypesRel().GetTargets()] + [1])
    scene.refuse_oversized_matrices(frames, cards=len(scene.cards) + count * meshes, per_frame=FRAME_BYTES
                                    + count * INSTANCE_BYTES_PER_FRAME)
    protos = _prototypes(stage, scene, inst, count)
    parent = _world_matrices(caches, inst.GetPrim())  # (F, 4, 4)
    # every instance's transform at every frame, as column-vector matrices: (F, I, 4, 4)
    xforms = np.array([np.array(inst.ComputeInstanceTransformsAtTime(
        t, t, UsdGeom.PointInstancer.IncludeProtoXform, UsdGeom.PointInstancer.IgnoreMask)) for t in times])
    xforms = parent[:, None] @ np.swapaxes(xforms, -1, -2)
    proto_index = np.array([np.array(inst.GetProtoIndicesAttr().Get(t)) for t in times])  # (F, I)
    count = proto_index.shape[1] if frames else 0
    shown = _instances_shown(inst, times, count)
    for i in range(count):
        for pidx in np.unique(proto_index[:, i]).tolist():
            visible = (proto_index[:, i] == pidx) & shown[:, i]
            for name, rel, (points, uv, faces), (tex, threshold) in protos[pidx]:
                scene.cards.append(Card(name=f"{inst.GetPrim().GetName()}_{i}_{name}", points=points, uv=uv,
                                        faces=faces, texture=tex, cutoff=threshold, world=xforms[:, i] @ rel,
                                        visible=visible))


def _first_camera(stage: Usd.Stage, time: Usd.TimeCode) -> Camera | None:
    """The stage's first camera at ``time``, or None without one."""
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Camera):
            gf = UsdGeom.Camera(prim).GetCamera(time)
            ortho = gf.projection == Gf.Camera.Orthographic
            return camera_at(np.array(gf.transform).T, fov=gf.GetFieldOfView(Gf.Camera.FOVVertical),
                             aspect=gf.aspectRatio, near=gf.clippingRange.min,
                             projection="orthographic" if ortho else "perspective",
                             half_height=gf.verticalAperture * Gf.Camera.APERTURE_UNIT / 2 if ortho else None)
    return None
