"""``leafusd plot``: features, patterns or a scene's tracks as a figure."""

from __future__ import annotations

import argparse

from ..errors import InputError
from .options import add_force, add_json, add_output, add_scene, output_file, path_type, scene_or_input
from .parser import Parser
from .terminal import report

HELP = "Plot features or patterns (feature curves and the (θ, L1, L2) space), or a scene's tracks."
EXAMPLE = ("leafusd plot patterns.json -o patterns.png --samples features.json\n"
           "  leafusd plot samples/scenes/autumn_street.toml -o tracks.png")


def add_options(p: Parser) -> None:
    p.add_argument("input", metavar="INPUT", nargs="?", type=path_type,
                   help="features or patterns JSON, or a scene TOML (its leaves' paths)")
    add_scene(p, "scene TOML whose leaves' paths to draw, as export takes it; INPUT is then its patterns")
    p.add_argument("--patterns", help="patterns for a scene TOML that names none")
    add_output(p, "PNG to write")
    p.add_argument("--samples", help="features file to show under a patterns file's feature space")
    p.add_argument("--limit", type=int,
                   help="sequences or patterns drawn (default 8), or leaves (default 300)")
    add_force(p)
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from ..plot import plot_file, plot_scene_file

    output_file(args.output, "plot.png")
    scene_or_input(args)
    if args.scene:
        if args.input and args.patterns:
            raise InputError(f"two patterns files: {args.input} and --patterns {args.patterns}; give one")
        plot_scene_file(args.scene, args.output, patterns=args.patterns or args.input,
                        limit=300 if args.limit is None else args.limit)
    elif args.input:
        plot_file(args.input, args.output, samples=args.samples, limit=8 if args.limit is None else args.limit)
    else:
        raise InputError("give what to plot: INPUT (features or patterns JSON, or a scene TOML) or --scene TOML")
    inputs = [f for f in (args.input, args.scene, args.patterns, args.samples) if f]
    report(args, f"wrote {args.output}", summary={}, inputs=inputs, outputs=[args.output])
    return 0
