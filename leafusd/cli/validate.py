"""``leafusd validate``: an export folder's validation, renders and reference renders."""

from __future__ import annotations

import argparse

from .options import add_allow_outside, add_json, path_type
from .parser import Parser
from .terminal import print_json, show

HELP = ("Validate an export folder: USD and glTF validation, renders of every format against each other, and "
        "against reference renders.")
EXAMPLE = "leafusd validate out/ --reference ref/ --min-psnr 40"


def add_options(p: Parser) -> None:
    core = p.core_options()  # the keyword arguments of validate and checks
    p.add_argument("folder", metavar="OUT_DIR", type=path_type, help="a folder that `leafusd export` wrote")
    core.add_argument("--reference", metavar="REF_DIR", type=path_type,
                      help="reference renders from `leafusd render --reference-out`")
    core.add_argument("--min-psnr", type=float, default=40.0,
                      help="least PSNR against the reference, dB (default 40)")
    add_allow_outside(core)
    add_json(p, "print the report as JSON")


def run(args: argparse.Namespace) -> int:
    from ..validate import checks, report_text, validate

    options = args.parser.core_keywords(args)
    findings = validate(args.folder, **options)
    failed = any(f.status == "fail" for f in findings)
    if args.json:
        rules = [{"check": c.name, "rule": c.describe()} for c in checks(**options)]
        print_json(args, summary={"passed": not failed, "rules": rules, "checks": [f.__dict__ for f in findings]},
                   inputs=[args.folder] + ([args.reference] if args.reference else []))
    elif not args.quiet or failed:
        show(args.parser.spell_keywords(report_text(findings)))
    return 1 if failed else 0
