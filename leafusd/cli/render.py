"""``leafusd render``: an exported file drawn by the reference compositor."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import InputError
from ..text import plural
from .options import (
    add_allow_outside,
    add_force,
    add_jobs,
    add_json,
    add_output,
    frames_type,
    path_type,
    size_type,
)
from .parser import Parser
from .terminal import progress_bar, report, show

HELP = "Render an exported file with the reference compositor: PNG frames, an MP4 or a GIF."
EXAMPLE = ("leafusd render out/autumn_street.glb -o out/frames --frames 0:90 --size 640x360 --jobs 2\n"
           "  leafusd render out/autumn_street.usdc -o out/preview.mp4\n"
           "  leafusd render out/autumn_street.usdc --reference-out ref/ --size 320x180")


def add_options(p: Parser) -> None:
    from .. import exchange  # the registry of formats: names only, no reader loaded

    core = p.core_options()  # render's keyword arguments
    readable = [s for f in exchange.formats() if f.reader is not None for s in f.suffixes]
    p.add_argument("file", metavar="FILE", type=path_type, help=", ".join(readable))
    add_output(p, "a folder (frame_00000.png, ...), a .mp4 (H.264) or a .gif (preview)", required=False)
    core.add_argument("--frames", type=frames_type, help="A:B (B excluded), A: or N; 0-based (default: all)")
    core.add_argument("--size", type=size_type,
                      help="WxH in pixels (default: 720 px high, at the camera's aspect)")
    core.add_argument("--background", help="an image to fill the frame behind every card")
    add_jobs(core, "processes rendering frames in parallel")
    core.add_argument("--reference-out", metavar="REF_DIR", type=path_type,
                      help="also write reference renders (a few frames and a manifest) for `leafusd validate`")
    add_allow_outside(core)
    add_force(p, "frames")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from ..render import render

    if args.output is None and args.reference_out is None:
        raise InputError("give -o OUT (a folder, .mp4 or .gif), --reference-out REF_DIR, or both")
    with progress_bar("render", not args.quiet) as bar:  # a folder's old frames: refused, or replaced whole (--force)
        summary = render(args.file, args.output, force=args.force, progress=bar, **args.parser.core_keywords(args))
    if summary["default_camera"] and not args.quiet:  # with --json, on stderr: stdout holds the JSON
        show(f"{args.file}: has no camera; drew it from the default view (looking along -Z at its cards)",
             stream=sys.stderr if args.json else sys.stdout)
    first, last = summary["frames"]
    size = f"{summary['size'][0]}x{summary['size'][1]}"
    where = []
    if args.output and str(args.output).lower().endswith(".gif"):  # a preview: scaled down as it is written
        from ..files.gif import preview_size

        summary["gif_size"] = list(preview_size(tuple(summary["size"])))
        where.append(f"{args.output} (a {summary['gif_size'][0]}x{summary['gif_size'][1]} preview)")
    elif args.output:
        where.append(str(args.output))
    if args.reference_out:
        where.append(f"reference frames {summary['reference']['frames']} to {args.reference_out}")
    outputs = summary.pop("outputs")
    if args.reference_out:
        ref = Path(args.reference_out)
        outputs += [ref / f"frame_{f:05d}.png" for f in summary["reference"]["frames"]] + [ref / "manifest.json"]
    report(args, f"rendered frames {first} to {last} of {summary['name']} ({plural(summary['cards'], 'card')}) at "
                 f"{size}: {'; '.join(where)}",
           summary=summary, inputs=[args.file], outputs=outputs)
    return 0
