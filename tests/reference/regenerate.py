"""Regenerate the committed reference renders (run it when a change to the compositor or the exporters is meant
to change what the sample scenes look like, and look at the new PNGs before committing them):

    .venv/bin/python tests/reference/regenerate.py

For each sample scene (the autumn street in sprite mode and the cherry blossom in tilt mode) it exports a small,
fixed version (SAMPLE_LEAVES[scene] leaves over SAMPLE_DURATION s, the scene file's own seed) and writes
``leafusd render --reference-out`` renders of its .usdc at 320x180 into tests/reference/<scene>/.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENES = ("autumn_street", "cherry_blossom")
SAMPLE_LEAVES = {"autumn_street": 80, "cherry_blossom": 200}  # petals are small: more of them
SAMPLE_DURATION = 3.0
SIZE = (320, 180)


def export_sample(scene: str, out: Path) -> dict:
    """The fixed export that the references show: .usdc, .glb and .gltf in ``out``."""
    from leafusd import export
    from leafusd.exchange import jsonio, scenefile

    patterns = jsonio.read(ROOT / "samples" / "patterns" / "maple.json", "leafusd.patterns")
    cfg = scenefile.load_scene(ROOT / "samples" / "scenes" / f"{scene}.toml", leaves=SAMPLE_LEAVES[scene],
                               duration=SAMPLE_DURATION)
    return export.export(patterns, cfg, out, formats=["usdc", "glb", "gltf"], instancing="xform", force=True)


def main() -> None:
    from leafusd import render

    for scene in SCENES:
        with tempfile.TemporaryDirectory() as tmp:
            export_sample(scene, Path(tmp))
            source = Path(tmp) / f"{scene}.usdc"
            ref = ROOT / "tests" / "reference" / scene
            for old in ref.glob("*"):
                old.unlink()
            data = render.read_scene(source)
            frames = render.reference_frames(range(data.frames))
            manifest = render.write_reference(ref, data, source, frames, SIZE)
            print(f"{ref}: frames {manifest['frames']} at {SIZE[0]}x{SIZE[1]}", file=sys.stderr)


if __name__ == "__main__":
    main()
