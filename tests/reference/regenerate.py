"""Regenerate the committed reference renders (run it when a change to the compositor or the exporters is meant
to change what the sample scenes look like, and look at the new PNGs before committing them):

    .venv/bin/python tests/reference/regenerate.py

For the sample autumn street in each mode (sprite, the 3-D tilt mode in which cards turn over, and sprite mode
with flat layers under an orthographic camera) it exports a
small, fixed version (SAMPLE_LEAVES leaves over SAMPLE_DURATION s, the scene file's own seed) and writes
``leafusd render --reference-out`` renders of its .usdc at 320x180 into tests/reference/<reference>/. (The cherry
blossom's petals are 1-2 px at this size: too small for a reference to see a swapped side.)
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: reference folder -> (sample scene, mode, layer mode)
REFERENCES = {"autumn_street": ("autumn_street", "sprite", "perspective"),
              "autumn_street_tilt": ("autumn_street", "tilt", "perspective"),
              "autumn_street_flat": ("autumn_street", "sprite", "flat")}
SAMPLE_LEAVES = 80
SAMPLE_DURATION = 3.0
SIZE = (320, 180)


def export_sample(reference: str, out: Path) -> dict:
    """The fixed export that a reference shows: <scene>.usdc, .glb and .gltf in ``out``."""
    from leafusd import export
    from leafusd.exchange import scenefile
    from leafusd.files import jsonio

    scene, mode, layer_mode = REFERENCES[reference]
    patterns = jsonio.read(ROOT / "samples" / "patterns" / "maple.json", "leafusd.patterns")
    cfg = scenefile.load_scene(ROOT / "samples" / "scenes" / f"{scene}.toml", leaves=SAMPLE_LEAVES,
                               duration=SAMPLE_DURATION)
    cfg.mode, cfg.layer_mode = mode, layer_mode
    return export.export(patterns, cfg, out, formats=["usdc", "glb", "gltf"], instancing="xform", force=True)


def main() -> None:
    from leafusd import render

    for reference, (scene, _, _) in REFERENCES.items():
        with tempfile.TemporaryDirectory() as tmp:
            export_sample(reference, Path(tmp))
            source = Path(tmp) / f"{scene}.usdc"
            ref = ROOT / "tests" / "reference" / reference
            for old in ref.glob("*"):
                old.unlink()
            data = render.read_scene(source)
            frames = render.reference_frames(range(data.frames))
            manifest = render.write_reference(ref, data, source, frames, SIZE)
            print(f"{ref}: frames {manifest['frames']} at {SIZE[0]}x{SIZE[1]}", file=sys.stderr)


if __name__ == "__main__":
    main()
