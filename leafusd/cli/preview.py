"""``leafusd preview``: an export played in the browser."""

from __future__ import annotations

import argparse

from .options import path_type
from .parser import Parser
from .terminal import say, show

HELP = ("Play an export in the browser: serve a three.js page on localhost that draws the .glb through its camera, "
        "with play, scrub, layer and side controls.")
EXAMPLE = "leafusd preview out/\n  leafusd preview out/autumn_street.glb --port 0 --no-open"


def add_options(p: Parser) -> None:
    core = p.core_options()  # serve's keyword arguments
    p.add_argument("path", metavar="PATH", type=path_type,
                   help="an export folder (its .glb, else its .gltf), a .glb or a .gltf")
    core.add_argument("--port", type=int, default=8000,
                      help="port to listen on; 0 picks a free one (default 8000)")
    core.add_argument("--host", default="127.0.0.1",
                      help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--no-open", action="store_true", help="do not open the system browser; only print the URL")


def run(args: argparse.Namespace) -> int:
    from ..preview import serve

    def announce(address: str) -> None:
        # always shown (also with --quiet): the URL is what the command is for
        show(f"leafusd preview: serving {args.path} at {address} (Ctrl-C to stop)", flush=True)

    serve(args.path, open_browser=not args.no_open, announce=announce, **args.parser.core_keywords(args))
    say(args, "leafusd preview: stopped")
    return 0
