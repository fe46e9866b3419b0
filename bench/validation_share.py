"""How much of each command that reads or writes leafusd JSON goes to schema validation.

Each command runs as a user runs it, in a fresh process (bench/timing.py), with the schema checks timed:
schema.validate (every leafusd JSON document read or written, with the compiled verdict and, for a document it
refuses, jsonschema's message), schema.check_schema and the scene TOML's validate_scene. The share is their
seconds over the process's wall time. Medians of --repeats. Target: at most 10% of each command.

The commands, in one temporary folder:
- synth: 3 clips (its writes: truth.json, capture.json);
- extract: those clips (its write: features.json);
- compare: features.json against truth.json;
- learn: features.json, 200 networks x 80 neurons x 10,000 steps (reads features, writes patterns.json);
- plot: patterns.json over its samples (reads both);
- export: the sample patterns (samples/patterns/maple.json) in the sample scene, 300 leaves over 4 s, .glb
  (reads the patterns and the scene TOML);
- render --reference-out and validate --reference on that export (write and read a reference manifest).

Then each leafusd JSON document these wrote is validated in this process by leafusd and by the plain
jsonschema.Draft202012Validator it replaces, the peer of the same run.

    python bench/validation_share.py                 # about 2 minutes
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import jsonschema

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import timing  # noqa: E402

from leafusd.files import schema  # noqa: E402

PATTERNS = timing.ROOT / "samples" / "patterns" / "maple.json"
SCENE = timing.ROOT / "samples" / "scenes" / "autumn_street.toml"


def commands(tmp: Path) -> list[tuple[str, list[str]]]:
    foot, feats, pats, out, ref = tmp / "footage", tmp / "features.json", tmp / "patterns.json", tmp / "out", \
        tmp / "ref"
    return [
        ("synth (3 clips)", ["synth", "-o", str(foot), "--clips", "3", "--seed", "7", "--force", "--quiet"]),
        ("extract (3 clips)", ["extract", str(foot), "-o", str(feats), "--quiet"]),
        ("compare", ["compare", str(feats), str(foot / "truth.json"), "--json"]),
        ("learn (200 x 80 x 10,000)", ["learn", str(feats), "-o", str(pats), "--networks", "200", "--neurons", "80",
                                       "--quiet"]),
        ("plot (patterns over samples)", ["plot", str(pats), "-o", str(tmp / "p.png"), "--samples", str(feats),
                                          "--quiet"]),
        ("export (300 leaves, 4 s, .glb)", ["export", str(PATTERNS), "-o", str(out), "--scene", str(SCENE),
                                             "--format", "glb", "--leaves", "300", "--duration", "4", "--force",
                                             "--quiet"]),
        ("render --reference-out", ["render", str(out / "autumn_street.glb"), "--reference-out", str(ref),
                                    "--size", "320x180", "--force", "--quiet"]),
        ("validate --reference", ["validate", str(out), "--reference", str(ref), "--quiet"]),
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2-core machine)")
    worst = 0.0
    with tempfile.TemporaryDirectory(prefix="leafusd-share-") as tmp:
        for what, cmd in commands(Path(tmp)):
            runs = [timing.run(cmd) for _ in range(args.repeats)]
            wall = timing.median([r.wall for r in runs])
            valid = timing.median([sum(r.spent.get(t, 0.0) for t in timing.VALIDATION) for r in runs])
            share = timing.median([r.share() for r in runs])
            worst = max(worst, share)
            print(f"{what:32} {wall:7.2f} s   validation {valid * 1e3:7.1f} ms   {100 * share:5.2f}%")
        print("the same documents validated in this process (median of 5), leafusd against the plain "
              "jsonschema.Draft202012Validator that it replaces:")
        for path in sorted(Path(tmp).rglob("*.json")):
            doc = json.loads(path.read_text())
            fmt = doc.get("format")
            if fmt not in schema.FORMATS:
                continue
            schema_doc = schema.load_schema(schema.FORMATS[fmt][0])
            plain = jsonschema.Draft202012Validator(schema_doc)
            ours = timing.median_seconds(lambda doc=doc, fmt=fmt: schema.validate(doc, fmt))
            theirs = timing.median_seconds(
                lambda doc=doc, plain=plain: jsonschema.exceptions.best_match(plain.iter_errors(doc)))
            print(f"  {path.name:16} {path.stat().st_size / 1e3:8.0f} kB   leafusd {ours * 1e3:7.2f} ms   "
                  f"jsonschema {theirs * 1e3:8.1f} ms   {theirs / ours:5.0f}x")
    print(f"largest share {100 * worst:.2f}% (target at most 10%): {'met' if worst <= 0.10 else 'NOT met'}")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
