"""``leafusd samples``: the samples that ship with leafusd, listed or copied into a folder."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .options import add_json, path_type
from .parser import Parser
from .terminal import say

HELP = ("List the samples that ship with leafusd (scenes, patterns, features, sprites, backgrounds), or copy them "
        "into DIR/samples, so that the documentation's samples/... commands work from DIR.")
EXAMPLE = "leafusd samples copy .\n  leafusd samples"


def add_options(p: Parser) -> None:
    p.add_argument("action", nargs="?", choices=("list", "copy"), default="list",
                   help="list them (the default), or copy them into DIR")
    p.add_argument("folder", nargs="?", metavar="DIR", type=path_type,
                   help="with copy: the folder to make samples/ in (created if missing)")
    p.add_argument("--force", action="store_true",
                   help="copy into a DIR/samples that already holds files: the sample files replace those of their "
                        "names, the rest stays")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from ..shipped import FOLDER, copy_samples, sample_files

    if args.action == "list":
        if args.folder is not None:
            args.parser.error(f"a folder ({args.folder}) goes with 'copy': leafusd samples copy {args.folder}")
        groups = sample_files()
        if args.json:
            print(json.dumps({"command": "samples", "inputs": [], "outputs": [], "summary": groups,
                              "warnings": []}, indent=2))
        else:
            for group, names in groups.items():
                say(args, f"{group}/: {', '.join(names)}")
            say(args, "copy them with: leafusd samples copy DIR")
        return 0
    if args.folder is None:
        args.parser.error("copy needs the folder to copy the samples into: leafusd samples copy DIR")
    written = copy_samples(args.folder, force=args.force)
    if args.json:
        print(json.dumps({"command": "samples", "inputs": [], "outputs": [str(p) for p in written],
                          "summary": {"folder": str(Path(args.folder) / FOLDER), "files": len(written)},
                          "warnings": []}, indent=2))
    else:
        there = "" if Path(args.folder).resolve() == Path.cwd() else f"cd {args.folder} && "
        say(args, f"copied {len(written)} sample files into {Path(args.folder) / FOLDER} (scenes/, patterns/, "
                  f"features/, sprites/, backgrounds/); try: {there}leafusd export samples/patterns/maple.json "
                  "-o out --scene samples/scenes/autumn_street.toml")
    return 0
