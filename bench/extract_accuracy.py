"""Accuracy of `leafusd extract` against the exact truth of synthesized footage.

Synthesizes footage with a seed the tests do not use, extracts it, and prints the median and 95th-percentile
error of each feature against truth.json (theta modulo 180, only where the outline is elongated), and the
fraction of frames tracked, on the default footage (H.264). Then compares the background models on a subset,
which is how the default was chosen, and the same subset written losslessly (FFV1).

    python bench/extract_accuracy.py [--clips 70] [--seed 20261212] [--subset 12]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from leafusd import evaluate, extract, synth

TARGETS = {"theta": 0.3, "l1": 0.7, "l2": 0.7, "cx": 0.3, "cy": 0.3, "dx": 0.15, "dy": 0.15}


def table(title: str, summary: dict) -> None:
    print(f"\n{title}")
    print(f"  {'feature':8} {'median':>8} {'p95':>8} {'target':>8} {'frames':>7}")
    for k in ("theta", "l1", "l2", "cx", "cy", "dx", "dy"):
        v = summary[k]
        ok = "ok" if v["median"] <= TARGETS[k] else "MISSED"
        print(f"  {k:8} {v['median']:8.4f} {v['p95']:8.4f} {TARGETS[k]:8.2f} {v['n']:7d}  {ok}")
    t = summary["tracked"]
    print(f"  tracked  {100 * t['fraction']:.2f}% of {t['frames']} frames (target 99%)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", type=int, default=70)
    ap.add_argument("--seed", type=int, default=20261212)
    ap.add_argument("--subset", type=int, default=12, help="clips for the background and codec comparisons")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        truth = synth.synthesize(root / "h264", clips=args.clips, seed=args.seed, jobs=args.jobs)
        t1 = time.perf_counter()
        doc = extract.extract([root / "h264"], jobs=2)
        t2 = time.perf_counter()
        print(f"{args.clips} clips, seed {args.seed}: synthesized in {t1 - t0:.1f} s, extracted in {t2 - t1:.1f} s")
        print(f"units: theta in degrees, the rest in px (dx, dy in px per frame); ELONGATED = {evaluate.ELONGATED}")
        table("median background (default), H.264 footage (default)", evaluate.summary(doc, truth))
        if doc["rejected"]:
            print("  rejected:", doc["rejected"])

        sub = sorted((root / "h264").glob("clip_*.mp4"))[: args.subset]
        names = {p.name for p in sub}
        sub_truth = {**truth, "sequences": [s for s in truth["sequences"] if s["source"] in names]}
        print(f"\nbackground models on {len(sub)} clips (median error; tracked)")
        print(f"  {'model':8}" + "".join(f"{k:>8}" for k in TARGETS) + f"{'tracked':>9}")
        for name in extract.BACKGROUNDS:
            s = evaluate.summary(extract.extract(sub, background=name), sub_truth)
            print(f"  {name:8}" + "".join(f"{s[k]['median']:8.3f}" for k in TARGETS)
                  + f"{100 * s['tracked']['fraction']:8.1f}%")

        synth.synthesize(root / "ffv1", clips=len(sub), seed=args.seed, codec="ffv1", jobs=args.jobs)
        lossless = extract.extract([root / "ffv1"])
        for s in lossless["sequences"]:
            s["source"] = s["source"].replace(".avi", ".mp4")
        mb = sum(p.stat().st_size for p in (root / "ffv1").glob("*.avi")) / len(sub) / 1e6
        mb264 = sum(p.stat().st_size for p in sub) / len(sub) / 1e6
        table(f"lossless FFV1 on the same {len(sub)} clips ({mb:.1f} MB a clip; H.264 {mb264:.2f} MB)",
              evaluate.summary(lossless, sub_truth))


if __name__ == "__main__":
    main()
