"""``leafusd demo``: the whole pipeline on the built-in sample."""

from __future__ import annotations

import argparse

from ..files import publish
from .options import add_force, add_jobs, add_json, add_seed, path_type
from .parser import Parser
from .terminal import announce_compile, print_json, progress_bar, show

HELP = ("Run the whole pipeline on the built-in sample: synthesize footage, extract, learn, export the autumn "
        "street in every format, render previews and validate.")
EXAMPLE = "leafusd demo -o demo-out\n  leafusd demo -o small --clips 6 --leaves 40 --duration 3 --json"


def add_options(p: Parser) -> None:
    core = p.core_options()  # demo's keyword arguments
    p.add_argument("-o", "--output", default="demo-out", type=path_type,
                   help="folder for everything (default demo-out)")
    core.add_argument("--clips", type=int, default=70, help="clips of footage to synthesize (default 70)")
    core.add_argument("--leaves", type=int, help="override the scene's leaf count (default: the scene's)")
    core.add_argument("--duration", type=float, help="override the shot length, seconds (default: the scene's)")
    core.add_argument("--networks", type=int, default=50, help="SOMs to train (default 50)")
    add_seed(core, "random seed of footage and learning")
    add_jobs(core, "processes for synthesis, extraction and rendering, and threads for learning")
    add_force(p, "anything")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from ..demo import demo, summary_text

    publish.refuse_filled(args.output, publish.held(args.output, ["*", ".*"]), force=args.force, option="-o",
                          what="files", remedy="if they are an earlier demo's, pass force=True to replace what the "
                          "demo writes there")

    def bars(label: str):
        return progress_bar(label, not args.quiet)

    announce_compile(args)
    summary = demo(args.output, progress=bars, **args.parser.core_keywords(args))
    if args.json:
        print_json(args, summary={k: v for k, v in summary.items() if k != "files"}, outputs=summary["files"])
    elif not args.quiet or not summary["valid"]:
        show(summary_text(summary))
    return 0 if summary["valid"] else 1
