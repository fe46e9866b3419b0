"""``leafusd learn``: 1-D self-organizing maps whose weights are new falling patterns."""

from __future__ import annotations

import argparse

from ..text import plural
from .options import add_force, add_jobs, add_json, add_output, add_seed, output_file, path_type, sigma_type
from .parser import Parser
from .terminal import announce_compile, report

HELP = "Learn falling motion: train 1-D self-organizing maps whose weights are new patterns."
EXAMPLE = "leafusd learn features.json -o patterns.json --networks 50 --sigma 3:15 --seed 1"


def add_options(p: Parser) -> None:
    core = p.core_options()  # learn's keyword arguments
    p.add_argument("features", metavar="FEATURES", type=path_type, help="features JSON (from leafusd extract)")
    add_output(p, "patterns JSON to write")
    core.add_argument("--networks", type=int, default=50, help="networks, one pattern each (default 50)")
    core.add_argument("--neurons", type=int, default=70, help="neurons per network (default 70)")
    core.add_argument("--sigma", type=sigma_type, default="3:15",
                      help="start radius of the neighbourhood in neurons: S, or A:B drawn per network (default "
                           "3:15)")
    core.add_argument("--alpha", dest="alpha0", metavar="ALPHA", type=float, default=0.5,
                      help="start learning rate, decays to 0.01 (default 0.5)")
    core.add_argument("--steps", type=int, default=10_000, help="training steps per network (default 10000)")
    core.add_argument("--subset", type=int, default=3, help="sequences per network (default 3)")
    add_seed(core)
    add_jobs(core, "threads training the networks; the patterns are the same for any count")
    add_force(p)
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from ..files import jsonio
    from ..learn import learn

    output_file(args.output, "patterns.json")
    features = jsonio.read(args.features, "leafusd.features")
    announce_compile(args)
    doc = learn(features, source=str(args.features), **args.parser.core_keywords(args))
    jsonio.write(args.output, doc, "leafusd.patterns")
    report(args, f"wrote {plural(len(doc['patterns']), 'pattern')} of {plural(args.neurons, 'neuron')}, learned "
                 f"from {plural(len(features['sequences']), 'sequence')}, to {args.output}",
           summary={"patterns": len(doc["patterns"]), "neurons": args.neurons,
                    "sequences": len(features["sequences"])},
           inputs=[args.features], outputs=[args.output])
    return 0
