"""``leafusd synth``: test footage with its ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..choices import CODECS, CONDITION_PRESETS, KINDS, TEXTURES
from ..errors import InputError
from ..text import plural
from .options import add_force, add_jobs, add_json, add_output, add_seed, path_type, size_type
from .parser import Parser
from .terminal import progress_bar, report

HELP = "Synthesize test footage of falling flat objects, with ground truth (truth.json)."
EXAMPLE = "leafusd synth -o footage/ --clips 70 --seed 1"

#: The appearance options that take a number: flag, metavar, help.
APPEARANCE = (
    ("--texture-contrast", "FRAC", "the pattern's dark parts are 1 - FRAC of the rest, FRAC at most 0.9 (default 0.6)"),
    ("--tone", "RATIO", "the object's mean albedo over the wall's, 0.05-5 (0.4: 60%% darker than the wall)"),
    ("--wall-level", "DN", "the wall's median luminance before the light, 5-235 DN (a leaf's wall: about 78)"),
    ("--wall-texture", "DEPTH", "paint grain, mottling, stains and, on some walls, mortar lines of this strength "
                                "(at most 0.5)"),
    ("--light-angle", "DEG", "cast the shadow by geometry: the light DEG off the camera's axis, at most 75 (default "
                             "30)"),
    ("--wall-distance", "M", "the object's gap to the wall where it comes closest, m, at most 1 (default 0.1)"),
    ("--light-size", "DEG", "the light's angular diameter, at most 30 deg: the penumbra (default 2)"),
)


def add_options(p: Parser) -> None:
    core = p.core_options()  # synthesize's keyword arguments
    p.add_argument("out_dir", metavar="OUT_DIR", nargs="?", type=path_type, help="the output folder (the same as -o)")
    add_output(p, "output folder for the clips, truth.json and capture.json", required=False)
    core.add_argument("--clips", type=int, default=70, help="number of clips (default 70)")
    add_seed(core)
    core.add_argument("--fps", type=float, default=125.0, help="frame rate (default 125)")
    core.add_argument("--size", type=size_type, default=(480, 420), help="WIDTHxHEIGHT in px (default 480x420)")
    core.add_argument("--kind", default="leaf", choices=sorted(KINDS), help="object (default leaf)")
    core.add_argument("--codec", default="h264", choices=sorted(CODECS),
                      help="h264 (default: about 1 MB a clip, keeps the grain) or ffv1 (lossless, ~17 MB a clip)")
    add_jobs(core, "clips rendered in parallel processes")
    add_force(core, "the footage")
    add_json(p)
    g = p.core_options(call="conditions",
                       title="real-camera conditions (all off by default; none changes the motion or the truth)")
    g.add_argument("--conditions", default="clean", choices=list(CONDITION_PRESETS),
                   help="preset: clean (default, none), real (--color --shadow --flicker 0.06 --shake 1 "
                        "--exposure 0.5) or hard (real's shadow, flicker, shake and exposure; each clip draws its "
                        "own camera, texture, tone, wall and light); the flags below override it")
    g.add_argument("--color", action=argparse.BooleanOptionalAction, default=None,
                   help="colour footage, the wall painted a random hue (default: a monochrome camera)")
    g.add_argument("--shadow", action=argparse.BooleanOptionalAction, default=None,
                   help="the object casts a shadow on the wall (15-50%% darker, offset 0-30 px, soft or hard)")
    g.add_argument("--flicker", type=float, metavar="DEPTH",
                   help="mains flicker of this depth (fraction, at most 0.5; e.g. 0.06) plus auto-exposure drift")
    g.add_argument("--shake", type=float, metavar="PX", help="camera shake of about PX px (at most 3)")
    g.add_argument("--exposure", type=float, metavar="FRAC",
                   help="shutter time as a fraction of the frame interval, in (0, 1] (default 0.2)")
    g.add_argument("--intruder", action=argparse.BooleanOptionalAction, default=None,
                   help="a hand releases the object and leaves the frame in the first frames")
    g = p.core_options(call="conditions", title="object and wall appearance (all off by default; none changes the "
                                                "motion or the truth)")
    g.add_argument("--texture", choices=list(TEXTURES),
                   help="the object's pattern: veins (leaf: the scan's own, strengthened), stripes or blotches")
    for flag, metavar, helptext in APPEARANCE:
        g.add_argument(flag, type=float, metavar=metavar, help=helptext)


def run(args: argparse.Namespace) -> int:
    from ..synth import make_conditions, synthesize

    if args.out_dir and args.output and Path(args.out_dir).resolve() != Path(args.output).resolve():
        raise InputError(f"two output folders: {args.out_dir} and -o {args.output}; give one")
    out = args.output or args.out_dir
    if out is None:
        raise InputError("give the output folder: -o OUT_DIR (or OUT_DIR)")
    with progress_bar("synth", not args.quiet) as bar:
        looks = args.parser.core_keywords(args, "conditions")
        conditions = make_conditions(looks.pop("conditions"), **looks)
        truth = synthesize(out, progress=bar, conditions=conditions, **args.parser.core_keywords(args))
    frames = sum(len(s["frames"]) for s in truth["sequences"])
    files = [s["source"] for s in truth["sequences"]] + ["truth.json", "capture.json"]
    report(args, f"wrote {plural(len(truth['sequences']), 'clip')} ({plural(frames, 'frame')}) and truth.json to {out}",
           summary={"folder": str(out), "clips": len(truth["sequences"]), "frames": frames},
           outputs=[Path(out) / f for f in files])
    return 0
