"""`leafusd learn` and `leafusd compare` on a features file of 2.5 million frames (about 200 MB).

The file is made from the sample (samples/features/maple_small.json, 12 sequences, 890 frames) by
replicating its sequences with jitter, in two layouts:

- short: 33,700 sequences of 50-90 frames, as `leafusd extract` writes for 33,700 clips (each replica shifted
  by up to 40 px, scaled by 0.8-1.2, with 0.3 px of noise on the centroid);
- long: 12 sequences of 208,000 frames, each the replicas of one sample sequence joined end to end (the
  layout where a network's three sequences hold 625,000 frames).

The truth file for compare is the same frames without the measurement noise, and the features file is that
plus noise, so compare matches every frame. Both are written as compact JSON (what any JSON writer gives; leafusd's
own writer indents, which makes the same frames about 1.5 times as large).

Each command runs as a user runs it, in a fresh process (`bench/timing.py`), with learn's defaults (50 networks
of 70 neurons, 10,000 steps). Printed, medians of --repeats: wall time, peak resident memory, and the seconds
and share of schema validation. Targets: learn within 60 s and 4 GB; validation at most 10% of each command.

Then the reader alone, in one run, taking turns in fresh processes: `jsonio.read` (orjson, the strict parser
judging what orjson might read otherwise) against the strict parser alone (the reader before orjson), with the
ratio of their medians. Target: `jsonio.read` faster.

    python bench/big_features.py                   # both layouts, 3 runs each (about 5 minutes)
    python bench/big_features.py --layout short --repeats 1
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import timing  # noqa: E402

from leafusd.features import backward_difference  # noqa: E402
from leafusd.files import jsonio, schema  # noqa: E402

SAMPLE = timing.ROOT / "samples" / "features" / "maple_small.json"
SEED = 20261216


def jittered(s: dict, rng: np.random.Generator) -> tuple[dict, dict]:
    """One replica of sample sequence ``s``: the true values (shifted, scaled) and the measured ones (plus noise).
    Values as the float64 arrays of cx, cy, theta, l1, l2, elongation."""
    n = len(s["frames"])
    k = rng.uniform(0.8, 1.2)
    true = {"cx": np.asarray(s["cx"]) + rng.uniform(-40, 40), "cy": np.asarray(s["cy"]) + rng.uniform(-20, 20),
            "theta": np.asarray(s["theta"], dtype=np.float64), "l1": np.asarray(s["l1"]) * k,
            "l2": np.asarray(s["l2"]) * k, "elongation": np.asarray(s["elongation"], dtype=np.float64)}
    noise = {"cx": 0.3, "cy": 0.3, "theta": 0.5, "l1": 0.2, "l2": 0.2, "elongation": 0.02}
    measured = {key: v + rng.normal(0.0, noise[key], n) for key, v in true.items()}
    measured["elongation"] = np.maximum(measured["elongation"], 1.0)
    return true, measured


def record(seq_id: str, frame_size: list, values: dict) -> dict:
    """A sequences[] entry from per-frame arrays, rounded to 4 decimals as extract writes them."""
    out = {"id": seq_id, "source": seq_id.split("#")[0] + ".mp4", "frame_size": frame_size,
           "frames": list(range(len(values["cx"])))}
    v = dict(values, dx=backward_difference(values["cx"]), dy=backward_difference(values["cy"]))
    for key in ("cx", "cy", "theta", "l1", "l2", "dx", "dy", "elongation"):
        out[key] = np.round(v[key], 4).tolist()
    return out


def build(folder: Path, frames: int, layout: str) -> tuple[Path, Path, int, int]:
    """features.json and truth.json of about ``frames`` frames (``layout`` short or long) in ``folder``; returns
    their paths, the number of sequences and the number of frames."""
    sample = json.loads(SAMPLE.read_text())
    rng = np.random.default_rng(SEED)
    truth, features = [], []
    total = 0
    if layout == "short":
        r = 0
        while total < frames:
            for s in sample["sequences"]:
                t, m = jittered(s, rng)
                name = f"{s['id']}_{r:05d}"
                truth.append(record(name, s["frame_size"], t))
                features.append(record(name, s["frame_size"], m))
                total += len(s["frames"])
            r += 1
    else:
        per = frames // len(sample["sequences"])
        for s in sample["sequences"]:
            parts = []
            while sum(len(p[0]["cx"]) for p in parts) < per:
                parts.append(jittered(s, rng))
            # the replicas joined end to end (dx and dy jump where one replica ends: bench data, not a fall)
            t = {k: np.concatenate([pt[k] for pt, _ in parts])[:per] for k in parts[0][0]}
            m = {k: np.concatenate([pm[k] for _, pm in parts])[:per] for k in parts[0][1]}
            truth.append(record(s["id"], s["frame_size"], t))
            features.append(record(s["id"], s["frame_size"], m))
            total += per
    head = {k: sample[k] for k in ("format", "version", "fps", "pixel_size")}
    paths = []
    for name, seqs in (("features.json", features), ("truth.json", truth)):
        doc = dict(copy.deepcopy(head), generator="bench/big_features.py", sequences=seqs)
        schema.validate(doc, "leafusd.features", source=name)
        path = folder / name
        path.write_text(json.dumps(doc, allow_nan=False))
        paths.append(path)
    return paths[0], paths[1], len(features), total


def report(what: str, runs: list[timing.Run]) -> tuple[float, float, float]:
    wall = timing.median([r.wall for r in runs])
    peak = timing.median([r.peak_mb for r in runs])
    valid = timing.median([sum(r.spent.get(t, 0.0) for t in timing.VALIDATION) for r in runs])
    share = timing.median([r.share() for r in runs])
    print(f"  {what}: {wall:.1f} s (runs: {timing.seconds(runs)}), peak {peak / 1024:.2f} GB; "
          f"validation {valid:.2f} s, {100 * share:.1f}% of the command")
    return wall, peak, share


def read_seconds(reader: str, path: str) -> float:
    """Seconds to read and validate ``path`` as a features file with ``reader``: ``two-tier`` (jsonio.read) or
    ``strict`` (the strict parser on the file's text, then the same validation: the reader before orjson)."""
    t = time.perf_counter()
    if reader == "two-tier":
        jsonio.read(path, "leafusd.features")
    else:
        doc = jsonio.parse(Path(path).read_text(encoding="utf-8"), source=path)
        schema.validate(doc, "leafusd.features", source=path)
    return time.perf_counter() - t


def compare_readers(feats: Path, repeats: int) -> bool:
    """Both readers on ``feats``, taking turns, each in a fresh process; prints their medians and the ratio."""
    spent: dict[str, list[float]] = {"strict": [], "two-tier": []}
    for _ in range(repeats):
        for reader in spent:
            out = subprocess.run([sys.executable, __file__, "--read", reader, str(feats)], check=True,
                                 capture_output=True, text=True)
            spent[reader].append(float(out.stdout))
    strict, fast = timing.median(spent["strict"]), timing.median(spent["two-tier"])
    runs = {k: ", ".join(f"{s:.2f}" for s in v) for k, v in spent.items()}
    print(f"  read and validate features.json: jsonio.read {fast:.2f} s (runs: {runs['two-tier']}), the strict "
          f"parser alone {strict:.2f} s (runs: {runs['strict']}): {strict / fast:.1f}x faster")
    return fast < strict


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2_500_000)
    ap.add_argument("--layout", choices=["short", "long", "both"], default="both")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--build", type=Path, help=argparse.SUPPRESS)  # only build the files in this folder
    ap.add_argument("--read", nargs=2, help=argparse.SUPPRESS)  # only time one reader (READER FILE)
    args = ap.parse_args(argv)
    if args.build:
        print(json.dumps(build(args.build, args.frames, args.layout)[2:]))
        return 0
    if args.read:
        print(read_seconds(*args.read))
        return 0
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2-core machine)")
    ok = True
    for layout in (["short", "long"] if args.layout == "both" else [args.layout]):
        with tempfile.TemporaryDirectory(prefix="leafusd-big-") as tmp:
            folder = Path(tmp)
            # built by a child: a forked command starts with its parent's memory counted in its peak, so this
            # process stays small
            made = subprocess.run([sys.executable, __file__, "--build", str(folder), "--layout", layout,
                                   "--frames", str(args.frames)], check=True, capture_output=True, text=True)
            n_seq, n_frames = json.loads(made.stdout)
            feats, truth = folder / "features.json", folder / "truth.json"
            size = feats.stat().st_size / 1e6
            print(f"{layout}: {n_seq} sequences, {n_frames} frames, features.json {size:.0f} MB, "
                  f"truth.json {truth.stat().st_size / 1e6:.0f} MB")
            out = folder / "patterns.json"
            learn_runs = [timing.run(["learn", str(feats), "-o", str(out), "--quiet"])
                          for _ in range(args.repeats)]
            wall, peak, share = report("learn (50 networks x 70 neurons x 10,000 steps)", learn_runs)
            ok &= wall <= 60 and peak <= 4096 and share <= 0.10
            compare_runs = [timing.run(["compare", str(feats), str(truth), "--json"]) for _ in range(args.repeats)]
            _, _, cshare = report("compare", compare_runs)
            ok &= cshare <= 0.10
            ok &= compare_readers(feats, args.repeats)
    print(f"targets (learn within 60 s and 4 GB; validation at most 10% of each command; jsonio.read faster than "
          f"the strict parser): "
          f"{'met' if ok else 'NOT met'}")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
