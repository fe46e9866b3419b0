"""Regenerate the derived sample assets (provenance in samples/README.md).

    python samples/make_assets.py [--shared ../shared/assets]

- sprites/maple_XX.png: copies of the CC0 ambientCG LeafSet021 cut-outs;
- sprites/maple_XX_back.png: their lower sides, derived by leafusd.sprites.derive_back (mirrored, paler, less
  saturated);
- sprites/cherry_petal.png and cherry_petal_back.png: drawn here from the petal outline of leafusd.synth;
- backgrounds/autumn_forest.png: a copy of the CC0 Poly Haven autumn_forest_04 front crop;
- features/maple_small.json: the exact features of 12 synthesized maple-leaf falls (seed 2026);
- patterns/maple.json: 50 patterns learned from 40 synthesized falls (seed 2026).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np

from leafusd import learn, sprites, synth
from leafusd.files import image, jsonio

HERE = Path(__file__).resolve().parent


def cherry_petal(size: int = 256) -> np.ndarray:
    """A cherry petal: the synthesizer's notched outline, pale pink, deeper at the base, with faint veins."""
    outline = synth.petal_model().outline  # unit coordinates, b up, max radius 1
    pts = np.c_[outline[:, 0], -outline[:, 1]] * (0.47 * size) + size / 2.0
    alpha = synth.polygon_coverage(pts, size, size)
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    u, v = (x + 0.5) / size - 0.5, (y + 0.5) / size - 0.5  # v grows towards the base (down)
    base = np.clip(v + 0.5, 0.0, 1.0)[..., None]
    tip, root = np.array([252.0, 226.0, 234.0]), np.array([232.0, 140.0, 170.0])
    rgb = tip * (1 - base**2) + root * base**2
    veins = 0.5 + 0.5 * np.cos(np.arctan2(u, v + 0.55) * 40.0)
    rgb = rgb * (1.0 - 0.05 * veins[..., None] * base)
    rgba = np.dstack([np.clip(rgb, 0, 255), alpha * 255.0]).round().astype(np.uint8)
    return rgba


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shared", type=Path, default=HERE.parent.parent / "shared" / "assets")
    args = ap.parse_args()
    leaves = args.shared / "leaves-ambientcg-LeafSet021"
    for i in range(8):
        rgba = image.read_rgba(leaves / f"leaf_{i:02d}.png")
        image.write_png(HERE / "sprites" / f"maple_{i:02d}.png", rgba)
        image.write_png(HERE / "sprites" / f"maple_{i:02d}_back.png", sprites.derive_back(rgba))
    petal = cherry_petal()
    image.write_png(HERE / "sprites" / "cherry_petal.png", petal)
    image.write_png(HERE / "sprites" / "cherry_petal_back.png", sprites.derive_back(petal, pale=0.2, saturation=0.8))
    plate = args.shared / "background-polyhaven-autumn_forest_04" / "autumn_forest_04_crop_front.png"
    shutil.copy(plate, HERE / "backgrounds" / "autumn_forest.png")
    jsonio.write(HERE / "features" / "maple_small.json", synth.truth_features(clips=12, seed=2026),
                 "leafusd.features")
    falls = synth.truth_features(clips=40, seed=2026)
    jsonio.write(HERE / "patterns" / "maple.json", learn.learn(falls, networks=50, seed=2026, source="synth seed 2026"),
                 "leafusd.patterns")


if __name__ == "__main__":
    main()
