"""``leafusd plot``: features, patterns or a scene's tracks as a figure."""

from __future__ import annotations

import argparse

from .options import add_json, add_output
from .parser import Parser
from .terminal import report

HELP = "Plot features or patterns (feature curves and the (θ, L1, L2) space), or a scene's tracks."
EXAMPLE = ("leafusd plot patterns.json -o patterns.png --samples features.json\n"
           "  leafusd plot samples/scenes/autumn_street.toml -o tracks.png")


def add_options(p: Parser) -> None:
    p.add_argument("file", metavar="FILE", help="features or patterns JSON, or a scene TOML (its leaves' paths)")
    p.add_argument("--patterns", help="patterns for a scene TOML that names none")
    add_output(p, "PNG to write")
    p.add_argument("--samples", help="features file to show under a patterns file's feature space")
    p.add_argument("--limit", type=int,
                   help="sequences or patterns drawn (default 8), or leaves (default 300)")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from ..plot import plot_file, plot_scene_file

    if str(args.file).endswith(".toml"):
        plot_scene_file(args.file, args.output, patterns=args.patterns, limit=300 if args.limit is None else args.limit)
    else:
        plot_file(args.file, args.output, samples=args.samples, limit=8 if args.limit is None else args.limit)
    inputs = [args.file] + [f for f in (args.patterns, args.samples) if f]
    report(args, f"wrote {args.output}", summary={}, inputs=inputs, outputs=[args.output])
    return 0
