"""Import a USD or glTF file into Blender and dump what Blender made of each leaf.

Runs INSIDE Blender's Python (the ``bpy`` wheel's own venv, see setup_blender.sh), not in
the project's venv:

    .venv-blender/bin/python tests/interop/blender_dump.py --file X.usda --frames 0,7.5,20 \
        --names leaf_0000,leaf_0001 --out result.json [--instances] [--fps 30]

Output JSON (frame keys are ``format(frame, "g")``: "0", "7.5", "20"; matrices are 4x4 row-major,
so the translation is the last column, ``m[i][3]``)::

    {"blender": "5.0.1", "file": ..., "format": "usd"|"gltf", "fps": 30.0, "frame_range": [0, 30],
     "import_seconds": 0.3, "all_objects": [...names...],
     "objects": {obj.name: {"leaf": "leaf_0000", "type": "MESH", "parent": ..., "data": ...,
                            "constraints": [...], "modifiers": [...], "has_action": bool,
                            "frames": {"7.5": {"matrix_world": [[...]*4], "world_scale": [sx, sy, sz],
                                               "hide_viewport": bool, "hide_render": bool,
                                               "visible": bool}}}},
     "instancers": [names of point-cloud / mesh objects with a Geometry Nodes modifier],
     "instances": {"7.5": [{"matrix_world": ..., "name": prototype object, "object": ...,
                            "data": ..., "instance_object": ..., "instancer": ...,
                            "point_index": i, "random_id": int, "persistent_id": [...]}, ...]},
     "instancer_points": {"7.5": {instancer: {"position": [...], "orientation": [[w,x,y,z]...],
                                              "scale": [...], "proto_index": [...],
                                              "mask": [...]}}}}

Facts (Blender 5.0.1, see README.md): USD world = C @ M (C = Rx(+90 deg) on the root object for
upAxis Y); glTF world = C @ M @ C^-1; USD animated `visibility` is NOT imported (all hide flags
stay False); a PointInstancer drops invisibleIds points (mask False), so "point_index" maps an
instance row back to its point (= leaf) index; persistent_id[1] is the compacted row index.

An object is reported for leaf L when its name, without Blender's ".001"-style suffix, is L or
starts with L + "_front" / L + "_back". Without --names every object is reported.
Exit status: 0 ok, 2 bad arguments or import failure, 3 a requested name matched no object.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from pathlib import Path

import bpy

USD_SUFFIXES = {".usd", ".usda", ".usdc", ".usdz"}
GLTF_SUFFIXES = {".glb", ".gltf"}
_DUP_SUFFIX = re.compile(r"\.\d{3,}$")


def fail(code: int, msg: str) -> None:
    print(f"blender_dump: {msg}", file=sys.stderr, flush=True)
    sys.exit(code)


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--file", required=True, help=".usd/.usda/.usdc/.usdz/.glb/.gltf")
    p.add_argument("--frames", default="0", help="comma-separated frames, fractional allowed")
    p.add_argument("--names", default="", help="comma-separated leaf names (default: all objects)")
    p.add_argument("--out", required=True, help="JSON output path")
    p.add_argument(
        "--fps", type=float, default=30.0, help="scene fps set BEFORE import (glTF keys land on frame = t*fps)"
    )
    p.add_argument(
        "--instances", action="store_true", help="also dump Geometry Nodes instances (PointInstancer imports)"
    )
    return p.parse_args(argv)


def frame_key(f: float) -> str:
    return format(f, "g")


def base_name(name: str) -> str:
    return _DUP_SUFFIX.sub("", name)


def matches(obj_name: str, leaf: str) -> bool:
    b = base_name(obj_name)
    return b == leaf or b.startswith(leaf + "_front") or b.startswith(leaf + "_back")


def mat_rows(m) -> list[list[float]]:
    return [[float(v) for v in row] for row in m]


def set_fps(scene, fps: float) -> None:
    # fps is an int with fps_base a divisor: 29.97 -> fps=30000, fps_base=1001 style.
    if float(fps).is_integer():
        scene.render.fps, scene.render.fps_base = int(fps), 1.0
    else:
        scene.render.fps, scene.render.fps_base = round(fps * 1000), 1000.0


def do_import(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in USD_SUFFIXES:
        # Defaults otherwise. Animation (Transform Cache constraints, Mesh Sequence Cache
        # modifiers) has no switch; set_frame_range (default True) takes the stage's range.
        res = bpy.ops.wm.usd_import(filepath=str(path))
        kind = "usd"
    elif suffix in GLTF_SUFFIXES:
        res = bpy.ops.import_scene.gltf(filepath=str(path))
        kind = "gltf"
    else:
        fail(2, f"unsupported suffix {suffix!r} (want one of {sorted(USD_SUFFIXES | GLTF_SUFFIXES)})")
    if "FINISHED" not in res:
        fail(2, f"import of {path} returned {sorted(res)}")
    return kind


def instancer_objects() -> list:
    out = []
    for obj in bpy.context.scene.objects:
        if obj.type in {"POINTCLOUD", "MESH"} and any(m.type == "NODES" for m in obj.modifiers):
            out.append(obj)
    return out


def dump_instances(depsgraph, instancers: list) -> list[dict]:
    wanted = {o.name for o in instancers}
    rows = []
    for inst in depsgraph.object_instances:
        if not inst.is_instance:
            continue
        parent = inst.parent
        if parent is None or parent.original.name not in wanted:
            continue
        ob = inst.object
        iob = inst.instance_object
        rows.append(
            {
                # Copy now: the iterator's objects are temporary.
                "matrix_world": mat_rows(inst.matrix_world),
                "name": base_name(ob.original.name) if ob is not None else None,
                "object": ob.name if ob is not None else None,
                "data": ob.data.name if ob is not None and ob.data is not None else None,
                "instance_object": iob.name if iob is not None else None,
                "instancer": parent.original.name,
                "random_id": int(inst.random_id),
                "persistent_id": [int(v) for v in inst.persistent_id],
            }
        )
    return rows


def _attr_values(attrs, name: str):
    a = attrs.get(name)
    if a is None:
        return None
    out = []
    for d in a.data:
        if hasattr(d, "vector"):
            out.append([float(v) for v in d.vector])
        elif hasattr(d, "value"):
            v = d.value
            out.append([float(c) for c in v] if hasattr(v, "__len__") else v)
        else:
            return None
    return out


def dump_instancer_points(instancers: list) -> dict[str, dict]:
    """Per instancer, the point attributes BEFORE Geometry Nodes, i.e. what the importer read.

    Blender 5.0's USD importer writes position, orientation (w,x,y,z), scale, proto_index and
    mask (False for invisibleIds) on the point cloud; Instance on Points then drops the masked
    points, so instance k is the k-th point whose mask is True.
    """
    mods = [m for o in instancers for m in o.modifiers if m.type == "NODES" and m.show_viewport]
    for m in mods:
        m.show_viewport = False
    try:
        depsgraph = bpy.context.evaluated_depsgraph_get()
        out = {}
        for o in instancers:
            data = o.evaluated_get(depsgraph).data
            attrs = getattr(data, "attributes", None)
            if attrs is None:
                continue
            out[o.name] = {a.name: _attr_values(attrs, a.name) for a in attrs if not a.name.startswith(".")}
        return out
    finally:
        for m in mods:
            m.show_viewport = True


def main(argv: list[str]) -> int:
    args = parse_args(argv)
    path = Path(args.file).resolve()
    if not path.is_file():
        fail(2, f"no such file: {path}")
    try:
        frames = [float(s) for s in args.frames.split(",") if s.strip()]
    except ValueError:
        fail(2, f"bad --frames {args.frames!r}")
    names = [s.strip() for s in args.names.split(",") if s.strip()]

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    set_fps(scene, args.fps)

    t0 = time.perf_counter()
    try:
        kind = do_import(path)
    except RuntimeError as exc:  # bpy.ops raise RuntimeError on operator errors
        fail(2, f"import of {path} failed: {exc}")
    import_seconds = time.perf_counter() - t0
    scene = bpy.context.scene

    all_objects = sorted(o.name for o in scene.objects)
    if not all_objects:
        fail(2, f"import of {path} created no objects")

    selected: dict[str, str] = {}  # object name -> leaf name
    if names:
        missing = []
        for leaf in names:
            hits = [o.name for o in scene.objects if matches(o.name, leaf)]
            if not hits:
                missing.append(leaf)
            for h in hits:
                selected.setdefault(h, leaf)
        if missing:
            fail(3, f"no object for {missing} in {path}; objects found: {all_objects}")
    else:
        selected = {n: base_name(n) for n in all_objects}

    objects: dict[str, dict] = {}
    for name, leaf in sorted(selected.items()):
        obj = scene.objects[name]
        anim = obj.animation_data
        objects[name] = {
            "leaf": leaf,
            "type": obj.type,
            "parent": obj.parent.name if obj.parent else None,
            "data": obj.data.name if obj.data is not None else None,
            "constraints": [c.type for c in obj.constraints],
            "modifiers": [m.type for m in obj.modifiers],
            "has_action": bool(anim and anim.action),
            "frames": {},
        }

    instancers = instancer_objects()
    instances: dict[str, list] = {}
    instancer_points: dict[str, dict] = {}

    for f in frames:
        whole = math.floor(f)
        scene.frame_set(whole, subframe=f - whole)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for name in objects:
            obj = scene.objects[name]
            ev = obj.evaluated_get(depsgraph)
            m = ev.matrix_world
            objects[name]["frames"][frame_key(f)] = {
                "matrix_world": mat_rows(m),
                "world_scale": [float(v) for v in m.to_scale()],
                "hide_viewport": bool(ev.hide_viewport),
                "hide_render": bool(ev.hide_render),
                "visible": bool(obj.visible_get()),
            }
        if args.instances:
            rows = dump_instances(depsgraph, instancers)
            points = dump_instancer_points(instancers)
            # Instance k of an instancer is its k-th point with mask True (masked points dropped).
            seen: dict[str, int] = {}
            visible_idx = {
                name: (
                    [i for i, m in enumerate(p["mask"]) if m]
                    if p.get("mask") is not None
                    else list(range(len(p.get("position") or [])))
                )
                for name, p in points.items()
            }
            # a prototype of several meshes (a leaf's two cards) gives that many rows per point, point by point
            per_point = {}
            for r in rows:
                per_point[r["instancer"]] = per_point.get(r["instancer"], 0) + 1
            for name, count in per_point.items():
                shown = len(visible_idx.get(name, []))
                per_point[name] = count // shown if shown and count % shown == 0 else 1
            for r in rows:
                k = seen.get(r["instancer"], 0)
                seen[r["instancer"]] = k + 1
                idx = visible_idx.get(r["instancer"], [])
                k //= per_point[r["instancer"]]
                r["point_index"] = idx[k] if k < len(idx) else None
            instances[frame_key(f)] = rows
            instancer_points[frame_key(f)] = points

    result = {
        "blender": bpy.app.version_string,
        "file": str(path),
        "format": kind,
        "fps": scene.render.fps / scene.render.fps_base,
        "frame_range": [scene.frame_start, scene.frame_end],
        "import_seconds": round(import_seconds, 3),
        "all_objects": all_objects,
        "objects": objects,
        "instancers": [o.name for o in instancers],
        "instances": instances,
        "instancer_points": instancer_points,
    }
    Path(args.out).write_text(json.dumps(result, separators=(",", ":")))
    print(
        f"blender_dump: {len(objects)} objects, {sum(map(len, instances.values()))} instance "
        f"rows, {len(frames)} frames -> {args.out}",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
