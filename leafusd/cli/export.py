"""``leafusd export``: a scene of falling leaves as USD and glTF assets."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..choices import AUTO_POINTINSTANCER, INSTANCING, PACKAGES
from ..errors import InputError
from ..text import plural
from .options import (
    add_force,
    add_json,
    add_output,
    add_scene,
    add_seed,
    formats_type,
    path_type,
    scene_or_input,
    stem_type,
)
from .parser import Parser
from .terminal import progress_bar, report, warn

HELP = "Export a scene of falling leaves as animated USD (.usda, .usdc, .usdz) and glTF (.glb, .gltf) assets."
EXAMPLE = ("leafusd export samples/patterns/maple.json -o out --scene samples/scenes/autumn_street.toml "
           "--format usdc,glb")


def add_options(p: Parser) -> None:
    from .. import exchange  # the registry of formats: names only, no writer loaded

    core = p.core_options()  # export's keyword arguments
    scene = p.core_options(call="scene")  # load_scene's overrides
    p.add_argument("input", metavar="INPUT", nargs="?", type=path_type,
                   help="patterns JSON, features JSON or videos (default: the scene's patterns file); or the scene "
                        "TOML, as plot takes it")
    add_output(p, "output folder")
    add_scene(p, "scene TOML (default: the built-in defaults)")
    formats = exchange.writable()
    core.add_argument("--format", dest="formats", metavar="FORMAT", type=formats_type, default=formats,
                      help=f"comma-separated: {', '.join(formats)} (default all)")
    core.add_argument("--name", type=stem_type, help="file name stem (default: the scene's name)")
    core.add_argument("--instancing", default="auto", choices=sorted(INSTANCING),
                      help=f"xform (one prim per leaf), pointinstancer, or auto (above {AUTO_POINTINSTANCER} "
                           "leaves)")
    scene.add_argument("--leaves", type=int, help="override the scene's leaf count")
    scene.add_argument("--layers", type=int, help="override the scene's layer count")
    scene.add_argument("--fps", type=float, help="override the output frame rate")
    scene.add_argument("--duration", type=float, help="override the shot length, seconds")
    add_seed(scene, override="scene")
    add_force(core, "an export")
    core.add_argument("--package", choices=sorted(PACKAGES), help="also write a Unity package (com.leafusd.<name>/)")
    core.add_argument("--viewer", action="store_true",
                      help="also write viewer.html and viewer/ (three.js), which play the .glb from any static "
                           "server")
    core.add_argument("--split", type=int, metavar="N",
                      help="also write N .glb parts (<name>_partK.glb), each with its own animation of a run of "
                           "the leaves: Godot 3 animates at most 1024 nodes at once")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from ..exchange import scenefile
    from ..export import export, load_input

    scene_or_input(args)
    cfg = scenefile.load_scene(args.scene, **args.parser.core_keywords(args, "scene"))
    source = args.input or cfg.patterns_file
    if source is None:
        raise InputError("no INPUT given and the scene names no patterns file")
    patterns = load_input(source, seed=cfg.seed)
    with progress_bar("export", not args.quiet) as bar:
        summary = export(patterns, cfg, args.output, progress=bar, **args.parser.core_keywords(args))
    for warning in summary["warnings"]:
        warn(args, warning)
    # the instancing is a USD choice: a glTF-only export has none to tell
    usd = any(Path(f).suffix.startswith(".usd") for f in summary["files"])
    report(args, f"wrote {', '.join(Path(f).name for f in summary['files'])} to {summary['folder']}: "
                 f"{plural(summary['leaves'], 'leaf', 'leaves')}, {plural(summary['frames'], 'frame')} at "
                 f"{summary['fps']:g} fps" + (f" ({summary['instancing']})" if usd else ""),
           summary={k: v for k, v in summary.items() if k not in ("tracks", "files", "warnings")}
                   | {"instancing": summary["instancing"] if usd else None},
           inputs=[source] + ([args.scene] if args.scene else []), outputs=summary["files"])
    return 0
