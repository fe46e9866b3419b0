"""Accuracy of `leafusd extract` against the exact truth of synthesized footage, condition by condition.

Synthesizes footage with a seed and strengths the tests do not use, for each condition of a real shoot that
`leafusd synth` can make (clean grey and colour, a cast shadow, mains flicker, camera shake, motion blur at 60
fps, all of them together) and for the objects and walls of real leaves (dark, veined, striped, blotched and light
objects, detached shadows, the `hard` preset's mix), extracts it, and prints the median and 95th-percentile error
of each feature against truth.json (theta modulo 180, only where the outline is elongated), and the fraction of
frames tracked. Then compares the background models on clean clips, which is how the default was chosen, and the
same clips written losslessly (FFV1). Last, the committed clips that Blender's Cycles rendered (tests/data/cycles:
a real leaf scan tumbling in front of a textured wall, a soft shadow that is detached in some clips).

    python bench/extract_accuracy.py [--clips 24] [--seed 20261215] [--subset 12] [--cycles-only]
                                     [--hide-capture] [--only TEXT ...] [--no-comparisons]

``--hide-capture`` extracts every set without its capture.json (as a phone's or a webcam's footage comes), so each
clip's exposure is estimated from its frames' smear; the estimates are printed per set.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from leafusd import evaluate, extract, synth
from leafusd.files import jsonio

CYCLES = Path(__file__).resolve().parent.parent / "tests" / "data" / "cycles"

CLEAN = {"theta": 0.3, "l1": 0.7, "l2": 0.7, "cx": 0.3, "cy": 0.3, "dx": 0.15, "dy": 0.15}
REAL = {"theta": 1.0, "l1": 1.5, "l2": 1.5, "cx": 1.0, "cy": 1.0, "dx": 0.4, "dy": 0.4}

#: name -> (synthesize() options, targets, tracked target). Strengths differ from the tests' (seed 1234,
#: shake 1.0-1.5, flicker 0.06-0.08) and from the `real` preset's.
CONDITIONS = {
    "clean grey": ({}, CLEAN, 0.99),
    "clean colour": ({"color": True}, CLEAN, 0.99),
    "shadow, colour": ({"color": True, "shadow": True}, REAL, 0.95),
    "shadow, grey": ({"shadow": True}, REAL, 0.95),
    "flicker 9%": ({"flicker": 0.09}, REAL, 0.95),
    "shake 1.8 px": ({"shake": 1.8}, REAL, 0.95),
    "motion blur, 60 fps, exposure 1/3": ({"fps": 60.0, "exposure": 1 / 3}, REAL, 0.95),
    "all together (colour, shadow, flicker 9%, shake 1.8 px, exposure 0.45)": (
        {"conditions": "real", "flicker": 0.09, "shake": 1.8, "exposure": 0.45}, REAL, 0.95),
    # the objects real leaves are, which the extractor once dropped whole (issue 22); tone, wall and texture
    # strengths differ from tests/test_segment_cues.py's own generator and from the `hard` preset's draws
    "clean grey, a dark leaf (tone 0.55) on a light grey wall": ({"tone": 0.55, "wall_level": 180.0}, CLEAN, 0.99),
    "clean grey, veined leaf (contrast 0.7)": ({"texture": "veins", "texture_contrast": 0.7}, CLEAN, 0.99),
    "clean grey, striped leaf": ({"texture": "stripes", "texture_contrast": 0.55}, CLEAN, 0.99),
    "clean colour, blotched leaf": ({"color": True, "texture": "blotches", "texture_contrast": 0.65}, CLEAN, 0.99),
    "clean grey, a light leaf (tone 3) on a dark wall": ({"tone": 3.0, "wall_level": 30.0}, CLEAN, 0.99),
    "detached shadow on a textured wall, grey": (
        {"light_angle": 50.0, "wall_distance": 0.22, "wall_texture": 0.25}, REAL, 0.95),
    "detached shadow on a plain wall, colour": (
        {"color": True, "light_angle": 50.0, "wall_distance": 0.22}, REAL, 0.95),
    "hard (each clip: grey or colour, dark or light or textured, shadow, flicker, shake, blur)": (
        {"conditions": "hard"}, REAL, 0.95),
}


def table(title: str, summary: dict, targets: dict, tracked: float) -> None:
    print(f"\n{title}")
    print(f"  {'feature':8} {'median':>8} {'p95':>8} {'target':>8} {'frames':>7}")
    for k in ("theta", "l1", "l2", "cx", "cy", "dx", "dy"):
        v = summary[k]
        ok = "ok" if v["median"] <= targets[k] else "MISSED"
        print(f"  {k:8} {v['median']:8.4f} {v['p95']:8.4f} {targets[k]:8.2f} {v['n']:7d}  {ok}")
    t = summary["tracked"]
    ok = "ok" if t["fraction"] >= tracked else "MISSED"
    print(f"  tracked  {100 * t['fraction']:.2f}% of {t['frames']} frames (target {100 * tracked:.0f}%)  {ok}")


def extract_set(folder: Path, *, fps: float, jobs: int, hide_capture: bool) -> dict:
    """``extract`` of a footage folder; with ``hide_capture``, of its clips without the capture.json beside them
    (the exposure is then estimated, and its per-clip values printed)."""
    if not hide_capture:
        return extract.extract([folder], jobs=jobs)
    with tempfile.TemporaryDirectory() as tmp:
        for clip in sorted(folder.glob("clip_*")):
            (Path(tmp) / clip.name).symlink_to(clip.resolve())
        doc = extract.extract([Path(tmp)], fps=fps, jobs=jobs)
    values = [c["exposure"]["value"] for c in doc["clips"] if c.get("exposure")]
    if values:
        print(f"  exposure estimated: median {statistics.median(values):.3f}, per clip "
              + " ".join(f"{v:.2f}" for v in values))
    return doc


def cycles_clips(jobs: int, hide_capture: bool = False) -> None:
    """The committed Cycles clips against their truth.json, with the REAL targets."""
    truth = jsonio.read(CYCLES / "truth.json", "leafusd.features")
    t0 = time.perf_counter()
    doc = extract_set(CYCLES, fps=truth["fps"], jobs=jobs, hide_capture=hide_capture)
    table(f"Blender Cycles clips ({len(truth['sequences'])} in {CYCLES.name}/, extracted in "
          f"{time.perf_counter() - t0:.1f} s)", evaluate.summary(doc, truth), REAL, 0.95)
    for r in doc["rejected"]:
        print(f"  rejected: {Path(r['source']).name}: {r['reason']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", type=int, default=24, help="clips per condition")
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("--subset", type=int, default=12, help="clips for the background and codec comparisons")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cycles-only", action="store_true", help="only the committed Cycles clips")
    ap.add_argument("--hide-capture", action="store_true",
                    help="extract without capture.json: each clip's exposure is estimated from its frames")
    ap.add_argument("--only", nargs="+", metavar="TEXT",
                    help="only the sets whose name holds one of these texts (and the Cycles clips if one is 'cycles')")
    ap.add_argument("--no-comparisons", action="store_true",
                    help="skip the background-model and codec comparisons")
    args = ap.parse_args()
    print(f"units: theta in degrees, the rest in px (dx, dy in px per frame); ELONGATED = {evaluate.ELONGATED}")
    if args.cycles_only:
        cycles_clips(args.jobs, args.hide_capture)
        return
    chosen = [name for name in CONDITIONS if not args.only or any(t.lower() in name.lower() for t in args.only)]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for n, (name, (options, targets, tracked)) in enumerate(CONDITIONS.items()):
            if name not in chosen:
                continue
            folder = root / f"c{n}"
            t0 = time.perf_counter()
            looks = {k: v for k, v in options.items() if k not in ("fps", "conditions")}
            truth = synth.synthesize(folder, clips=args.clips, seed=args.seed, jobs=args.jobs,
                                     fps=options.get("fps", 125.0),
                                     conditions=synth.make_conditions(options.get("conditions", "clean"), **looks))
            t1 = time.perf_counter()
            doc = extract_set(folder, fps=truth["fps"], jobs=args.jobs, hide_capture=args.hide_capture)
            t2 = time.perf_counter()
            table(f"{name}: {args.clips} clips, seed {args.seed} (synthesized in {t1 - t0:.0f} s, extracted in "
                  f"{t2 - t1:.1f} s)", evaluate.summary(doc, truth), targets, tracked)
            if doc["rejected"]:
                print("  rejected:", doc["rejected"])
        if args.no_comparisons or args.only:
            if not args.only or any(t.lower() == "cycles" for t in args.only):
                cycles_clips(args.jobs, args.hide_capture)
            return

        clean = root / "c0"
        truth = synth.truth_features(clips=args.clips, seed=args.seed)
        sub = sorted(clean.glob("clip_*.mp4"))[: args.subset]
        names = {p.name for p in sub}
        sub_truth = {**truth, "sequences": [s for s in truth["sequences"] if s["source"] in names]}
        print(f"\nbackground models on {len(sub)} clean grey clips (median error; tracked)")
        print(f"  {'model':8}" + "".join(f"{k:>8}" for k in CLEAN) + f"{'tracked':>9}")
        for name in extract.BACKGROUNDS:
            s = evaluate.summary(extract.extract(sub, background=name), sub_truth)
            print(f"  {name:8}" + "".join(f"{s[k]['median']:8.3f}" for k in CLEAN)
                  + f"{100 * s['tracked']['fraction']:8.1f}%")

        synth.synthesize(root / "ffv1", clips=len(sub), seed=args.seed, codec="ffv1", jobs=args.jobs)
        lossless = extract.extract([root / "ffv1"])
        for s in lossless["sequences"]:
            s["source"] = s["source"].replace(".avi", ".mp4")
        mb = sum(p.stat().st_size for p in (root / "ffv1").glob("*.avi")) / len(sub) / 1e6
        mb264 = sum(p.stat().st_size for p in sub) / len(sub) / 1e6
        table(f"lossless FFV1 on the same {len(sub)} clips ({mb:.1f} MB a clip; H.264 {mb264:.2f} MB)",
              evaluate.summary(lossless, sub_truth), CLEAN, 0.99)
    cycles_clips(args.jobs)


if __name__ == "__main__":
    main()
