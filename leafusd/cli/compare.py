"""``leafusd compare``: extracted features against ground truth."""

from __future__ import annotations

import argparse

from ..errors import InputError
from .options import add_json, path_type
from .parser import Parser
from .terminal import print_json

HELP = "Compare extracted features with ground truth: median and 95th-percentile errors."
EXAMPLE = "leafusd compare features.json footage/truth.json"


def add_options(p: Parser) -> None:
    p.add_argument("features", type=path_type)
    p.add_argument("truth", type=path_type)
    add_json(p, "print the table as JSON")


def run(args: argparse.Namespace) -> int:
    from ..evaluate import summary
    from ..files import jsonio
    from ..records import check_sequences

    got = check_sequences(jsonio.read(args.features, "leafusd.features"), args.features)
    want = check_sequences(jsonio.read(args.truth, "leafusd.features"), args.truth)
    table = summary(got, want, names=(str(args.features), str(args.truth)))
    if not any(v["n"] for k, v in table.items() if k != "tracked"):
        raise InputError(f"{args.features} and {args.truth} share no frame (matched by clip and frame number); "
                         "nothing to compare")
    if args.json:
        print_json(args, summary=table, inputs=[args.features, args.truth])
    else:
        print(f"{'feature':8} {'median':>9} {'p95':>9} {'frames':>7}")
        for k, v in table.items():
            if k != "tracked":
                print(f"{k:8} {v['median']:9.4f} {v['p95']:9.4f} {v['n']:7d}")
        t = table["tracked"]
        print(f"tracked  {100 * t['fraction']:.2f}% of {t['frames']} frames")
    return 0
