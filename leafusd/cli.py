"""The ``leafusd`` command: a thin layer over the Python API.

The CLI parses: every option becomes a typed value here (sizes are tuples, frame runs are slices), and the core
takes those. Options common to commands come from one builder each (``-o``, ``--jobs``, ``--seed``, ``--json``;
``--quiet`` and ``--debug`` everywhere). The core's errors name its parameters; the CLI shows the option instead.

Exit codes: 0 ok, 1 validation failed, 2 bad usage or bad input, 3 a bug in leafusd. Errors name the file and the
problem; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import difflib
import gc
import json
import logging
import os
import re
import sys
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NoReturn

from . import __version__
from .errors import InputError, LeafusdError

EXAMPLES = {
    "synth": "leafusd synth -o footage/ --clips 70 --seed 1",
    "extract": "leafusd extract footage/ -o features.json --overlay overlays/",
    "compare": "leafusd compare features.json footage/truth.json",
    "learn": "leafusd learn features.json -o patterns.json --networks 50 --sigma 3:15 --seed 1",
    "export": "leafusd export samples/patterns/maple.json -o out --scene samples/scenes/autumn_street.toml "
              "--format usdc,glb",
    "plot": "leafusd plot patterns.json -o patterns.png --samples features.json\n"
            "  leafusd plot samples/scenes/autumn_street.toml -o tracks.png",
    "render": "leafusd render out/autumn_street.glb -o out/frames --frames 0:90 --size 640x360 --jobs 2\n"
              "  leafusd render out/autumn_street.usdc -o out/preview.mp4\n"
              "  leafusd render out/autumn_street.usdc --reference-out ref/ --size 320x180",
    "validate": "leafusd validate out/ --reference ref/ --min-psnr 40",
    "demo": "leafusd demo -o demo-out\n  leafusd demo -o small --clips 6 --leaves 40 --duration 3 --json",
    "preview": "leafusd preview out/\n  leafusd preview out/autumn_street.glb --port 0 --no-open",
}


class Parser(argparse.ArgumentParser):
    """argparse, with a suggestion for a mistyped subcommand or option."""

    def error(self, message: str) -> None:  # type: ignore[override]
        choices = []
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):  # top level: commands and their options
                choices += list(action.choices)
                for sub in action.choices.values():
                    choices += [o for a in sub._actions for o in a.option_strings]
            choices += list(action.option_strings)
        # what the user typed, as argparse quotes it: an invalid choice, or unrecognized options
        typed = re.findall(r"invalid choice: '([^']*)'", message)
        unrecognized = re.search(r"unrecognized arguments: (.*)", message)
        if unrecognized:
            typed += [w.split("=")[0] for w in unrecognized.group(1).split() if w.startswith("-")]
        hint = ""
        for w in typed:
            close = difflib.get_close_matches(w, choices, n=1, cutoff=0.6)
            if close and close[0] != w:
                hint = f" (did you mean {close[0]!r}?)"
                break
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}{hint}\n")


@contextmanager
def progress_bar(label: str, enabled: bool) -> Iterator[Callable[[int, int], None] | None]:
    """A rich progress bar on stderr when it is a terminal and not --quiet; otherwise nothing."""
    if not enabled or not sys.stderr.isatty():
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    with Progress("[bold]" + label, BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  transient=True) as bar:
        task = bar.add_task(label, total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield update


def seed_type(text: str) -> int:
    """argparse type of --seed: a non-negative integer (numpy's seeds)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer; got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer; got {value}")
    return value


def exposure_type(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number from 0 to 1; got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"is a share of the frame interval, from 0 to 1; got {text}")
    return value


def roi_type(text: str) -> tuple[int, int, int, int]:
    try:
        x, y, w, h = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be X,Y,W,H in px, e.g. 40,0,400,420; got {text!r}") from None
    if min(x, y) < 0 or w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"needs X, Y >= 0 and W, H >= 16; got {text!r}")
    return x, y, w, h


MAX_SIDE = 16384


def size_type(text: str) -> tuple[int, int]:
    """argparse type of --size: ``WxH`` in px, each side 1 to MAX_SIDE (each command checks its own least)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"want WxH in px, e.g. 480x420; got {text!r}") from None
    if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE):
        raise argparse.ArgumentTypeError(f"each side must be 1 to {MAX_SIDE} px; got {text!r}")
    return w, h


def frames_type(text: str) -> slice | None:
    """argparse type of --frames: ``A:B`` (B excluded), ``A:`` (to the end) or ``N``, 0-based, as a slice; empty
    means every frame."""
    if not text.strip():
        return None
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            run = slice(int(a) if a else 0, int(b) if b else None)
        else:
            run = slice(int(text), int(text) + 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"want A:B, A: or N (0-based frame numbers), got {text!r}") from None
    if run.start < 0 or (run.stop is not None and run.stop <= run.start):
        raise argparse.ArgumentTypeError(f"want 0 <= A < B, got {text!r}")
    return run


def sigma_type(text: str) -> float | tuple[float, float]:
    """argparse type of --sigma: ``S`` or ``A:B`` (a range drawn from per network); learn checks the values."""
    try:
        parts = [float(p) for p in text.split(":")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number or A:B; got {text!r}") from None
    if len(parts) not in (1, 2):
        raise argparse.ArgumentTypeError(f"must be a number or A:B; got {text!r}")
    return parts[0] if len(parts) == 1 else (parts[0], parts[1])


def formats_type(text: str) -> list[str]:
    """argparse type of --format: a comma-separated list of the formats leafusd writes (the registry's)."""
    from . import exchange

    chosen = [f for f in (part.strip() for part in text.split(",")) if f]
    if not chosen:
        raise argparse.ArgumentTypeError("names no format")
    try:
        return [exchange.get(f).name for f in chosen]
    except InputError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def stem_type(text: str) -> str:
    """argparse type of --name: a file name stem."""
    from .exchange.layout import check_stem

    try:
        return check_stem(text)
    except InputError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def say(args: argparse.Namespace, text: str) -> None:
    if not args.quiet:
        print(text)


def report(args: argparse.Namespace, summary: dict, text: str) -> None:
    """A command's summary: as JSON with --json, else as a sentence (unless --quiet)."""
    if getattr(args, "json", False):
        print(json.dumps(summary, indent=2))
    else:
        say(args, text)


# ---------------------------------------------------------------------------------------------- shared options
def add_output(p: argparse.ArgumentParser, helptext: str, *, required: bool = True) -> None:
    p.add_argument("-o", "--output", required=required, help=helptext)


def add_jobs(p: argparse.ArgumentParser, helptext: str, *, default: int | None = 1) -> None:
    """``--jobs``; a default of None is every CPU the process may use (the core resolves it)."""
    p.add_argument("--jobs", type=int, default=default,
                   help=f"{helptext} (default {default})" if default is not None
                   else f"{helptext} (default: every CPU this process may use)")


def add_seed(p: argparse.ArgumentParser, default: int | None, helptext: str = "random seed") -> None:
    p.add_argument("--seed", type=seed_type, default=default,
                   help=f"{helptext} (default {default})" if default is not None else helptext)


def add_allow_outside(p: argparse.ArgumentParser) -> None:
    p.add_argument("--allow-outside", action="store_true",
                   help="let the file name files outside its folder (USD sublayers, references, textures; glTF "
                        "buffers and images); by default they are refused")


def add_json(p: argparse.ArgumentParser, helptext: str = "print the summary as JSON") -> None:
    p.add_argument("--json", action="store_true", help=helptext)


# ---------------------------------------------------------------------------------------------- commands
def cmd_synth(args: argparse.Namespace) -> int:
    from .synth import synthesize

    if args.out_dir and args.output and Path(args.out_dir).resolve() != Path(args.output).resolve():
        raise InputError(f"two output folders: {args.out_dir} and -o {args.output}; give one")
    out = args.output or args.out_dir
    if out is None:
        raise InputError("give the output folder: -o OUT_DIR (or OUT_DIR)")
    with progress_bar("synth", not args.quiet) as bar:
        truth = synthesize(out, clips=args.clips, seed=args.seed, fps=args.fps,
                           size=args.size, kind=args.kind, codec=args.codec,
                           jobs=args.jobs, progress=bar, conditions=args.conditions, color=args.color,
                           shadow=args.shadow, flicker=args.flicker, shake=args.shake, exposure=args.exposure,
                           intruder=args.intruder, force=args.force, texture=args.texture,
                           texture_contrast=args.texture_contrast, tone=args.tone, wall_level=args.wall_level,
                           wall_texture=args.wall_texture, light_angle=args.light_angle,
                           wall_distance=args.wall_distance, light_size=args.light_size)
    frames = sum(len(s["frames"]) for s in truth["sequences"])
    report(args, {"folder": str(out), "clips": len(truth["sequences"]), "frames": frames,
                  "files": [s["source"] for s in truth["sequences"]] + ["truth.json", "capture.json"]},
           f"wrote {len(truth['sequences'])} clips ({frames} frames) and truth.json to {out}")
    return 0


def cmd_extract(args: argparse.Namespace) -> int:
    from .extract import extract, read_mask
    from .extraction.command import report_line
    from .files import jsonio

    mask = read_mask(args.mask) if args.mask else None
    with progress_bar("extract", not args.quiet) as bar:
        doc = extract(args.inputs, fps=args.fps, pixel_size=args.pixel_size, background=args.background,
                      samples=args.samples, min_area=args.min_area, exposure=args.exposure, roi=args.roi,
                      mask=mask, shadow_chroma=args.shadow_chroma, overlay=args.overlay, jobs=args.jobs,
                      progress=bar)
    for r in doc["rejected"]:
        print(f"{r['source']}: {r['reason']}", file=sys.stderr)
    # each clip's frames: in view, tracked, and dropped by reason (the rejected ones' too, when they were read)
    reports = [{"source": c["source"], "report": c["report"]} for c in doc["clips"]] + \
              [{"source": r["source"], "report": r["report"]} for r in doc["rejected"] if "report" in r]
    if not args.json:
        for c in reports:
            say(args, report_line(c["source"], c["report"]))
    if not doc["sequences"]:
        raise InputError("no input gave a usable sequence; nothing written")
    jsonio.write(args.output, doc, "leafusd.features")
    frames = sum(len(s["frames"]) for s in doc["sequences"])
    split = sum(1 for c in doc["clips"] if c["gaps"])
    report(args, {"output": str(args.output), "sequences": len(doc["sequences"]), "frames": frames,
                  "clips": len(doc["clips"]), "split": split, "rejected": doc["rejected"], "reports": reports,
                  "exposure": [{"source": c["source"], **c["exposure"]} for c in doc["clips"]]},
           f"wrote {len(doc['sequences'])} sequences ({frames} frames) from {len(doc['clips'])} clips "
              f"to {args.output}" + (f"; {split} clips split at gaps" if split else "")
              + (f"; {len(doc['rejected'])} inputs rejected" if doc["rejected"] else ""))
    return 2 if doc["rejected"] else 0


def cmd_compare(args: argparse.Namespace) -> int:
    from .evaluate import summary
    from .features import check_sequences
    from .files import jsonio

    got = check_sequences(jsonio.read(args.features, "leafusd.features"), args.features)
    want = check_sequences(jsonio.read(args.truth, "leafusd.features"), args.truth)
    table = summary(got, want, names=(str(args.features), str(args.truth)))
    if not any(v["n"] for k, v in table.items() if k != "tracked"):
        raise InputError(f"{args.features} and {args.truth} share no frame (matched by clip and frame number); "
                         "nothing to compare")
    if args.json:
        print(json.dumps(table, indent=1))
    else:
        print(f"{'feature':8} {'median':>9} {'p95':>9} {'frames':>7}")
        for k, v in table.items():
            if k != "tracked":
                print(f"{k:8} {v['median']:9.4f} {v['p95']:9.4f} {v['n']:7d}")
        t = table["tracked"]
        print(f"tracked  {100 * t['fraction']:.2f}% of {t['frames']} frames")
    return 0


def cmd_learn(args: argparse.Namespace) -> int:
    from .files import jsonio
    from .learn import learn

    features = jsonio.read(args.features, "leafusd.features")
    doc = learn(features, networks=args.networks, neurons=args.neurons, sigma=args.sigma,
                alpha0=args.alpha, steps=args.steps, subset=args.subset, seed=args.seed,
                source=str(args.features), jobs=args.jobs)
    jsonio.write(args.output, doc, "leafusd.patterns")
    report(args, {"output": str(args.output), "patterns": len(doc["patterns"]), "neurons": args.neurons,
                  "sequences": len(features["sequences"])},
           f"wrote {len(doc['patterns'])} patterns of {args.neurons} neurons, learned from "
              f"{len(features['sequences'])} sequences, to {args.output}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from .exchange import scenefile
    from .export import export, load_input

    formats = args.format
    cfg = scenefile.load_scene(args.scene, leaves=args.leaves, layers=args.layers, fps=args.fps,
                               duration=args.duration, seed=args.seed)
    source = args.input or cfg.patterns_file
    if source is None:
        raise InputError("no INPUT given and the scene names no patterns file")
    patterns = load_input(source, seed=cfg.seed)
    with progress_bar("export", not args.quiet) as bar:
        summary = export(patterns, cfg, args.output, formats=formats, name=args.name, instancing=args.instancing,
                         force=args.force, package=args.package, viewer=args.viewer, progress=bar, split=args.split)
    for warning in summary["warnings"]:
        print(f"leafusd export: warning: {warning}", file=sys.stderr)
    report(args, {k: v for k, v in summary.items() if k != "tracks"},
           f"wrote {', '.join(Path(f).name for f in summary['files'])} to {summary['folder']}: "
              f"{summary['leaves']} leaves, {summary['frames']} frames at {summary['fps']:g} fps "
              f"({summary['instancing']})")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from .plot import plot_file, plot_scene_file

    if str(args.file).endswith(".toml"):
        plot_scene_file(args.file, args.output, patterns=args.patterns, limit=300 if args.limit is None else args.limit)
    else:
        plot_file(args.file, args.output, samples=args.samples, limit=8 if args.limit is None else args.limit)
    report(args, {"output": str(args.output)}, f"wrote {args.output}")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from .render import render

    if args.output is None and args.reference_out is None:
        raise InputError("give -o OUT (a folder, .mp4 or .gif), --reference-out REF_DIR, or both")
    with progress_bar("render", not args.quiet) as bar:
        summary = render(args.file, args.output, frames=args.frames, size=args.size, background=args.background,
                         jobs=args.jobs, reference_out=args.reference_out, allow_outside=args.allow_outside,
                         progress=bar)
    if summary["default_camera"] and not args.quiet:  # with --json, on stderr: stdout holds the JSON
        print(f"{args.file}: has no camera; drew it from the default view (looking along -Z at its cards)",
              file=sys.stderr if args.json else sys.stdout)
    first, last = summary["frames"]
    where = [args.output] if args.output else []
    if args.reference_out:
        where.append(f"reference frames {summary['reference']['frames']} to {args.reference_out}")
    report(args, summary, f"rendered frames {first} to {last} of {summary['name']} ({summary['cards']} cards) at "
                          f"{summary['size'][0]}x{summary['size'][1]}: {'; '.join(str(w) for w in where)}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from .validate import checks, report_text, validate

    findings = validate(args.folder, reference=args.reference, min_psnr=args.min_psnr,
                        allow_outside=args.allow_outside)
    failed = any(f.status == "fail" for f in findings)
    if args.json:
        rules = [{"check": c.name, "rule": c.describe()} for c in checks(reference=args.reference,
                                                                          min_psnr=args.min_psnr,
                                                                          allow_outside=args.allow_outside)]
        print(json.dumps({"folder": str(args.folder), "passed": not failed, "rules": rules,
                          "checks": [f.__dict__ for f in findings]}, indent=2))
    elif not args.quiet or failed:
        print(report_text(findings))
    return 1 if failed else 0


def cmd_preview(args: argparse.Namespace) -> int:
    from .preview import serve

    def announce(address: str) -> None:
        # always shown (also with --quiet): the URL is what the command is for
        print(f"leafusd preview: serving {args.path} at {address} (Ctrl-C to stop)", flush=True)

    serve(args.path, host=args.host, port=args.port, open_browser=not args.no_open, announce=announce)
    say(args, "leafusd preview: stopped")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .demo import demo, summary_text

    def bars(label: str):
        return progress_bar(label, not args.quiet and not args.json)

    summary = demo(args.output, clips=args.clips, leaves=args.leaves, duration=args.duration,
                   networks=args.networks, seed=args.seed, jobs=args.jobs, progress=bars)
    if args.json:
        print(json.dumps(summary, indent=2))
    elif not args.quiet or not summary["valid"]:
        print(summary_text(summary))
    return 0 if summary["valid"] else 1


# ---------------------------------------------------------------------------------------------- parser
def build_parser() -> Parser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", help="show tracebacks")
    common.add_argument("--quiet", action="store_true", help="no progress bars, no summary")
    # the same flags after the command; without a default of their own, they keep what came before it
    after = argparse.ArgumentParser(add_help=False)
    after.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    after.add_argument("--quiet", action="store_true", default=argparse.SUPPRESS,
                       help="no progress bars, no summary")

    top = Parser(prog="leafusd", parents=[common], formatter_class=argparse.RawDescriptionHelpFormatter,
                 allow_abbrev=False,
                 description="Learn how flat objects fall from video and ship new falling motion as assets.",
                 epilog="examples:\n" + "\n".join(f"  {v}" for v in EXAMPLES.values()))
    top.add_argument("--version", action="version", version=f"leafusd {__version__}")
    sub = top.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)

    def add(name: str, helptext: str) -> Parser:
        p = sub.add_parser(name, parents=[after], help=helptext, description=helptext, allow_abbrev=False,
                           epilog=f"example:\n  {EXAMPLES[name]}", formatter_class=argparse.RawDescriptionHelpFormatter)
        p.set_defaults(parser=p)
        return p

    # plain names and numbers only: building the parser loads no OpenCV, numba, USD or NumPy (see choices.py)
    from . import exchange
    from .choices import (
        AUTO_POINTINSTANCER,
        BACKGROUNDS,
        CODECS,
        CONDITION_PRESETS,
        INSTANCING,
        KINDS,
        PACKAGES,
        SHADOW_CHROMA,
        TEXTURES,
    )

    p = add("synth", "Synthesize test footage of falling flat objects, with ground truth (truth.json).")
    p.add_argument("out_dir", metavar="OUT_DIR", nargs="?", help="the output folder (the same as -o)")
    add_output(p, "output folder for the clips, truth.json and capture.json", required=False)
    p.add_argument("--clips", type=int, default=70, help="number of clips (default 70)")
    add_seed(p, 0)
    p.add_argument("--fps", type=float, default=125.0, help="frame rate (default 125)")
    p.add_argument("--size", type=size_type, default=(480, 420), help="WIDTHxHEIGHT in px (default 480x420)")
    p.add_argument("--kind", default="leaf", choices=sorted(KINDS), help="object (default leaf)")
    p.add_argument("--codec", default="h264", choices=sorted(CODECS),
                   help="h264 (default: about 1 MB a clip, keeps the grain) or ffv1 (lossless, ~17 MB a clip)")
    add_jobs(p, "clips rendered in parallel processes")
    p.add_argument("--force", action="store_true", help="replace the footage already in OUT_DIR")
    add_json(p)
    g = p.add_argument_group("real-camera conditions (all off by default; none changes the motion or the truth)")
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
    g = p.add_argument_group("object and wall appearance (all off by default; none changes the motion or the truth)")
    g.add_argument("--texture", choices=list(TEXTURES),
                   help="the object's pattern: veins (leaf: the scan's own, strengthened), stripes or blotches")
    g.add_argument("--texture-contrast", type=float, metavar="FRAC",
                   help="the pattern's dark parts are 1 - FRAC of the rest, FRAC at most 0.9 (default 0.6)")
    g.add_argument("--tone", type=float, metavar="RATIO",
                   help="the object's mean albedo over the wall's, 0.05-5 (0.4: 60%% darker than the wall)")
    g.add_argument("--wall-level", type=float, metavar="DN",
                   help="the wall's median luminance before the light, 5-235 DN (a leaf's wall: about 78)")
    g.add_argument("--wall-texture", type=float, metavar="DEPTH",
                   help="paint grain, mottling, stains and, on some walls, mortar lines of this strength (at most 0.5)")
    g.add_argument("--light-angle", type=float, metavar="DEG",
                   help="cast the shadow by geometry: the light DEG off the camera's axis, at most 75 (default 30)")
    g.add_argument("--wall-distance", type=float, metavar="M",
                   help="the object's gap to the wall where it comes closest, m, at most 1 (default 0.1)")
    g.add_argument("--light-size", type=float, metavar="DEG",
                   help="the light's angular diameter, at most 30 deg: the penumbra (default 2)")
    p.set_defaults(func=cmd_synth)

    p = add("extract", "Extract the per-frame features [theta, L1, L2, dx, dy] from videos or frame folders.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="video files, folders of videos, frame folders")
    add_output(p, "features JSON to write")
    p.add_argument("--fps", type=float, help="frame rate, for frame folders (videos carry theirs)")
    p.add_argument("--pixel-size", type=float, help="metres per pixel, kept in the output for later stages")
    p.add_argument("--background", default="median", choices=sorted(BACKGROUNDS),
                   help="background model (default median: the most accurate measured)")
    p.add_argument("--samples", type=int, default=15, help="frames in the median background (default 15)")
    p.add_argument("--min-area", type=int, default=40, help="smallest object region in px (default 40)")
    p.add_argument("--exposure", type=exposure_type,
                   help="shutter time as a share of the frame interval (0-1), for the motion blur; default: "
                        "capture.json's, else 0 (no blur taken out)")
    p.add_argument("--roi", type=roi_type, metavar="X,Y,W,H",
                   help="use only this rectangle of the picture (px); features stay in full-frame pixels")
    p.add_argument("--mask", metavar="IMAGE",
                   help="image of the frame's size, white where the wall is; the rest is ignored")
    p.add_argument("--shadow-chroma", type=float, default=SHADOW_CHROMA, metavar="LOG",
                   help="how far a cast shadow's colour may stray from the wall's, in log units (default "
                        f"{SHADOW_CHROMA}: indoor light; 0.3 for shadows lit by a blue sky)")
    p.add_argument("--overlay", metavar="DIR",
                   help="write an MP4 a clip with the outline, the l1 x l2 box, the axis and the shadow drawn")
    add_jobs(p, "parallel processes: one clip decodes while another is segmented")
    add_json(p)
    p.set_defaults(func=cmd_extract)

    p = add("compare", "Compare extracted features with ground truth: median and 95th-percentile errors.")
    p.add_argument("features")
    p.add_argument("truth")
    add_json(p, "print the table as JSON")
    p.set_defaults(func=cmd_compare)

    p = add("learn", "Learn falling motion: train 1-D self-organizing maps whose weights are new patterns.")
    p.add_argument("features", metavar="FEATURES", help="features JSON (from leafusd extract)")
    add_output(p, "patterns JSON to write")
    p.add_argument("--networks", type=int, default=50, help="networks, one pattern each (default 50)")
    p.add_argument("--neurons", type=int, default=70, help="neurons per network (default 70)")
    p.add_argument("--sigma", type=sigma_type, default="3:15",
                   help="start radius of the neighbourhood in neurons: S, or A:B drawn per network (default 3:15)")
    p.add_argument("--alpha", type=float, default=0.5, help="start learning rate, decays to 0.01 (default 0.5)")
    p.add_argument("--steps", type=int, default=10_000, help="training steps per network (default 10000)")
    p.add_argument("--subset", type=int, default=3, help="sequences per network (default 3)")
    add_seed(p, 0)
    add_jobs(p, "threads training the networks; the patterns are the same for any count", default=None)
    add_json(p)
    p.set_defaults(func=cmd_learn)

    p = add("export", "Export a scene of falling leaves as animated USD (.usda, .usdc, .usdz) and glTF (.glb, .gltf) "
                      "assets.")
    p.add_argument("input", metavar="INPUT", nargs="?",
                   help="patterns JSON, features JSON or videos (default: the scene's patterns file)")
    add_output(p, "output folder")
    p.add_argument("--scene", help="scene TOML (default: the built-in defaults)")
    formats = exchange.writable()
    p.add_argument("--format", type=formats_type, default=formats,
                   help=f"comma-separated: {', '.join(formats)} (default all)")
    p.add_argument("--name", type=stem_type, help="file name stem (default: the scene's name)")
    p.add_argument("--instancing", default="auto", choices=sorted(INSTANCING),
                   help=f"xform (one prim per leaf), pointinstancer, or auto (above {AUTO_POINTINSTANCER} leaves)")
    p.add_argument("--leaves", type=int, help="override the scene's leaf count")
    p.add_argument("--layers", type=int, help="override the scene's layer count")
    p.add_argument("--fps", type=float, help="override the output frame rate")
    p.add_argument("--duration", type=float, help="override the shot length, seconds")
    add_seed(p, None, "override the scene's seed")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.add_argument("--package", choices=sorted(PACKAGES), help="also write a Unity package (com.leafusd.<name>/)")
    p.add_argument("--viewer", action="store_true",
                   help="also write viewer.html and viewer/ (three.js), which play the .glb from any static server")
    p.add_argument("--split", type=int, metavar="N",
                   help="also write N .glb parts (<name>_partK.glb), each with its own animation of a run of the "
                        "leaves: Godot 3 animates at most 1024 nodes at once")
    add_json(p)
    p.set_defaults(func=cmd_export)

    p = add("render", "Render an exported file with the reference compositor: PNG frames, an MP4 or a GIF.")
    readable = [s for f in exchange.formats() if f.reader is not None for s in f.suffixes]
    p.add_argument("file", metavar="FILE", help=", ".join(readable))
    add_output(p, "a folder (frame_00000.png, ...), a .mp4 (H.264) or a .gif (preview)", required=False)
    p.add_argument("--frames", type=frames_type, help="A:B (B excluded), A: or N; 0-based (default: all)")
    p.add_argument("--size", type=size_type, help="WxH in pixels (default: 720 px high, at the camera's aspect)")
    p.add_argument("--background", help="an image to fill the frame behind every card")
    add_jobs(p, "processes rendering frames in parallel")
    p.add_argument("--reference-out", metavar="REF_DIR",
                   help="also write reference renders (a few frames and a manifest) for `leafusd validate`")
    add_allow_outside(p)
    add_json(p)
    p.set_defaults(func=cmd_render)

    p = add("validate", "Validate an export folder: USD and glTF validation, renders of every format against "
                        "each other, and against reference renders.")
    p.add_argument("folder", metavar="OUT_DIR", help="a folder that `leafusd export` wrote")
    p.add_argument("--reference", metavar="REF_DIR", help="reference renders from `leafusd render --reference-out`")
    p.add_argument("--min-psnr", type=float, default=40.0, help="least PSNR against the reference, dB (default 40)")
    add_allow_outside(p)
    add_json(p, "print the report as JSON")
    p.set_defaults(func=cmd_validate)

    p = add("demo", "Run the whole pipeline on the built-in sample: synthesize footage, extract, learn, export the "
                    "autumn street in every format, render previews and validate.")
    p.add_argument("-o", "--output", default="demo-out", help="folder for everything (default demo-out)")
    p.add_argument("--clips", type=int, default=70, help="clips of footage to synthesize (default 70)")
    p.add_argument("--leaves", type=int, help="override the scene's leaf count (default: the scene's)")
    p.add_argument("--duration", type=float, help="override the shot length, seconds (default: the scene's)")
    p.add_argument("--networks", type=int, default=50, help="SOMs to train (default 50)")
    add_seed(p, 1, "random seed of footage and learning")
    add_jobs(p, "processes for synthesis, extraction and rendering, and threads for learning", default=2)
    add_json(p)
    p.set_defaults(func=cmd_demo)

    p = add("preview", "Play an export in the browser: serve a three.js page on localhost that draws the .glb through "
                       "its camera, with play, scrub, layer and side controls.")
    p.add_argument("path", metavar="PATH", help="an export folder (its .glb, else its .gltf), a .glb or a .gltf")
    p.add_argument("--port", type=int, default=8000, help="port to listen on; 0 picks a free one (default 8000)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--no-open", action="store_true", help="do not open the system browser; only print the URL")
    p.set_defaults(func=cmd_preview)

    p = add("plot", "Plot features or patterns (feature curves and the (θ, L1, L2) space), or a scene's tracks.")
    p.add_argument("file", metavar="FILE", help="features or patterns JSON, or a scene TOML (its leaves' paths)")
    p.add_argument("--patterns", help="patterns for a scene TOML that names none")
    add_output(p, "PNG to write")
    p.add_argument("--samples", help="features file to show under a patterns file's feature space")
    p.add_argument("--limit", type=int,
                   help="sequences or patterns drawn (default 8), or leaves (default 300)")
    add_json(p)
    p.set_defaults(func=cmd_plot)
    return top


#: Where a core parameter and its option's destination differ in name.
PARAMETER_DEST = {"alpha0": "alpha", "formats": "format", "out_dir": "output"}


def as_option(error: LeafusdError, parser: argparse.ArgumentParser) -> str:
    """An error's message with the parameter it names spelled as the command's option: ``min_area must be``
    becomes ``--min-area must be``, and ``pass force=True`` becomes ``pass --force``."""
    text, parameter = str(error), error.parameter
    if not parameter:
        return text
    dest = PARAMETER_DEST.get(parameter, parameter)
    flags = [a.option_strings[-1] for a in parser._actions if a.dest == dest and a.option_strings]
    if not flags:
        return text
    # the name leads the message, followed by a space or ": " (so a path that starts with it stays), or it is
    # spelled as a keyword argument, name=VALUE
    text = re.sub(rf"^{re.escape(parameter)}(?=:? )", flags[0], text)
    return re.sub(rf"\b{re.escape(parameter)}=\w+(?::\w+)?", flags[0], text, count=1)  # frames=A:B too


#: Exit code of a bug in leafusd (0 ok, 1 validation failed, 2 bad usage or input).
INTERNAL_ERROR = 3


#: What keeps OpenCV quiet (its own log, and the FFmpeg it decodes with), read when it is first loaded.
QUIET_OPENCV = {"OPENCV_LOG_LEVEL": "SILENT", "OPENCV_FFMPEG_LOGLEVEL": "-8"}


def quiet_libraries(*, debug: bool) -> None:
    """Keep the libraries' own log lines (USD's warnings, OpenCV's and ffmpeg's complaints) off the terminal unless
    ``--debug``: leafusd's message says what went wrong. With ``--debug`` they are shown, and leafusd's debug log
    (the ``leafusd.*`` loggers, where USD's diagnostics and the encoder's messages go) too."""
    log = logging.getLogger("leafusd")
    if not log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
        log.addHandler(handler)
    log.setLevel(logging.DEBUG if debug else logging.WARNING)
    log.propagate = False
    for name, quiet in QUIET_OPENCV.items():
        if not debug:
            os.environ.setdefault(name, quiet)
        elif os.environ.get(name) == quiet:  # a quiet level inherited from a run without --debug
            del os.environ[name]
    if "cv2" in sys.modules:  # already loaded
        cv2 = sys.modules["cv2"]
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_INFO if debug else cv2.utils.logging.LOG_LEVEL_SILENT)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    quiet_libraries(debug=args.debug)
    try:
        return int(args.func(args))
    except LeafusdError as e:
        if args.debug:
            traceback.print_exc()
        print(f"leafusd {args.command}: error: {as_option(e, args.parser)}", file=sys.stderr)
        return e.exit_code
    except OSError as e:  # e.g. an output folder that cannot be written
        if args.debug:
            traceback.print_exc()
        where = f"{e.filename}: " if e.filename else ""
        print(f"leafusd {args.command}: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        if args.debug:
            raise
        print(f"leafusd {args.command}: internal error: {type(e).__name__}: {e} "
              "(this is a bug in leafusd: please report it with the command and --debug's traceback)",
              file=sys.stderr)
        return INTERNAL_ERROR


def run(argv: list[str] | None = None) -> NoReturn:
    """The ``leafusd`` command: :func:`main`, then the exit without the interpreter's last collections.

    At exit CPython frees what the modules hold a reference cycle at a time; after a SOM kernel ran, numba's
    object graph made that 0.25-0.35 s of a 2 s ``leafusd learn`` (bench/learn_command.py). Frozen
    (:func:`gc.freeze`), those objects are left to the OS, which takes a process's memory back at once. Files and
    temporaries are closed and removed before: by the commands themselves and by :mod:`atexit`, which still runs.
    """
    code = main(argv)
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    run()
