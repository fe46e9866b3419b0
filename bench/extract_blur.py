"""Exposure estimated from the frames (no capture.json) against the true one, and the feature errors with the
exposure given, estimated and taken as 0, on footage folders made by `leafusd synth`.

    python bench/extract_blur.py FOLDER [FOLDER ...]
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

from leafusd import evaluate, extract

KEYS = ("theta", "l1", "l2", "cx", "cy", "dx", "dy")


def main() -> None:
    for folder in map(Path, sys.argv[1:]):
        true_e = json.loads((folder / "capture.json").read_text())["exposure"]
        truth = json.loads((folder / "truth.json").read_text())
        clips = sorted(folder.glob("clip_*"))
        with tempfile.TemporaryDirectory() as tmp:
            for p in clips:  # the clips without their capture.json
                (Path(tmp) / p.name).symlink_to(p.resolve())
            bare = sorted(Path(tmp).glob("clip_*"))
            docs = {"given": extract.extract(clips), "estimated": extract.extract(bare, fps=truth["fps"]),
                    "zero": extract.extract(bare, fps=truth["fps"], exposure=0.0)}
        est = [round(c["exposure"]["value"], 3) for c in docs["estimated"]["clips"]]
        print(f"{folder.name}: true exposure {true_e}; estimated per clip {est}")
        for name, doc in docs.items():
            s = evaluate.summary(doc, truth)
            print(f"  {name:9}" + "".join(f" {k} {s[k]['median']:.3f}" for k in KEYS))


if __name__ == "__main__":
    main()
