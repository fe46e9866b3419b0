"""``leafusd extract``: per-frame features from videos or frame folders."""

from __future__ import annotations

import argparse
import sys

from ..choices import BACKGROUNDS, SHADOW_CHROMA
from ..errors import InputError
from ..text import plural
from .options import (
    add_deprecated,
    add_force,
    add_jobs,
    add_json,
    add_output,
    output_file,
    path_type,
    refuse_filled,
    roi_type,
)
from .parser import Parser
from .terminal import progress_bar, report, say, show, warn

HELP = "Extract the per-frame features [theta, L1, L2, dx, dy] from videos or frame folders."
EXAMPLE = "leafusd extract footage/ -o features.json --overlay overlays/"


def add_options(p: Parser) -> None:
    core = p.core_options()  # extract's keyword arguments
    p.add_argument("inputs", nargs="+", metavar="INPUT", type=path_type,
                   help="video files, folders of videos, frame folders")
    add_output(p, "features JSON to write")
    fps = core.add_argument("--input-fps", dest="fps", type=float,
                            help="the footage's frame rate, for frame folders (videos carry theirs)")
    add_deprecated(core, "--fps", fps)
    core.add_argument("--pixel-size", type=float, help="metres per pixel, kept in the output for later stages")
    model = core.add_argument("--background-model", dest="background", default="median", choices=sorted(BACKGROUNDS),
                              help="background model (default median: the most accurate measured)")
    add_deprecated(core, "--background", model, choices=sorted(BACKGROUNDS))
    count = core.add_argument("--background-frames", dest="samples", type=int, default=15, metavar="N",
                              help="frames in the median background (default 15)")
    add_deprecated(core, "--samples", count)
    core.add_argument("--min-area", type=int, default=40, help="smallest object region in px (default 40)")
    core.add_argument("--exposure", type=float,
                      help="shutter time as a share of the frame interval (0-1), for the motion blur; default: "
                           "capture.json's, else 0 (no blur taken out)")
    core.add_argument("--roi", type=roi_type, metavar="X,Y,W,H",
                      help="use only this rectangle of the picture (px); features stay in full-frame pixels")
    p.add_argument("--mask", metavar="IMAGE", type=path_type,
                   help="image of the frame's size, white where the wall is; the rest is ignored")
    core.add_argument("--shadow-chroma", type=float, default=SHADOW_CHROMA, metavar="LOG",
                      help="how far a cast shadow's colour may stray from the wall's, in log units (default "
                           "%(default)s: indoor light; 0.3 for shadows lit by a blue sky)")
    core.add_argument("--overlay", metavar="DIR", type=path_type,
                      help="write an MP4 a clip with the outline, the l1 x l2 box, the axis and the shadow drawn")
    add_jobs(core, "parallel processes: one clip decodes while another is segmented")
    add_force(p, "overlay videos")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from ..extract import extract, read_mask
    from ..extraction.command import report_line
    from ..files import jsonio

    output_file(args.output, "features.json")
    if args.overlay:
        refuse_filled(args.overlay, "*.mp4", "overlay video", force=args.force, option="--overlay")
    mask = read_mask(args.mask) if args.mask else None
    with progress_bar("extract", not args.quiet) as bar:
        doc = extract(args.inputs, mask=mask, progress=bar, **args.parser.core_keywords(args))
    for r in doc["rejected"]:
        show(f"{r['source']}: {r['reason']}", stream=sys.stderr)
    # each clip's frames: in view, tracked, and dropped by reason (the rejected ones' too, when they were read)
    reports = [{"source": c["source"], "report": c["report"]} for c in doc["clips"]] + \
              [{"source": r["source"], "report": r["report"]} for r in doc["rejected"] if "report" in r]
    if not args.json:
        exposures = {c["source"]: c["exposure"] for c in doc["clips"]}
        for c in reports:
            say(args, report_line(c["source"], c["report"], exposures.get(c["source"])))
    if not doc["sequences"]:
        raise InputError("no input gave a usable sequence; nothing written")
    jsonio.write(args.output, doc, "leafusd.features")
    if not doc.get("pixel_size"):
        warn(args, _no_pixel_size(args.output))
    frames = sum(len(s["frames"]) for s in doc["sequences"])
    split = sum(1 for c in doc["clips"] if c["gaps"])
    report(args, f"wrote {plural(len(doc['sequences']), 'sequence')} ({plural(frames, 'frame')}) from "
                 f"{plural(len(doc['clips']), 'clip')} to {args.output}"
                 + (f"; {plural(split, 'clip')} split at gaps" if split else "")
                 + (f"; {plural(len(doc['rejected']), 'input')} rejected" if doc["rejected"] else ""),
           summary={"sequences": len(doc["sequences"]), "frames": frames, "clips": len(doc["clips"]), "split": split,
                    "rejected": doc["rejected"], "reports": reports,
                    "exposure": [{"source": c["source"], **c["exposure"]} for c in doc["clips"]]},
           inputs=args.inputs, outputs=[args.output])
    return 2 if doc["rejected"] else 0


def _no_pixel_size(output: str) -> str:
    """The warning for features written without a pixel size, which ``leafusd export`` refuses to build from."""
    from ..scene.build import PIXEL_SIZE_HOWTO

    return f"{output} has no pixel size, which leafusd export needs to size the scene in metres; {PIXEL_SIZE_HOWTO}"
