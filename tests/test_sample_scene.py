"""The sample scene reads: measured through the exported camera, as the compositor draws it at 960x540.

The figures (issue 14): near-layer leaves at least 40 px long, far-layer leaves at least 10 px, and at least 40
leaves in view at every frame of the 10 s. A leaf's length is the median over the frames it is in view of its
card's length on screen; a layer's figure is the median over its leaves.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from leafusd import export, render
from leafusd.compositor import Compositor
from leafusd.exchange import scenefile
from leafusd.files import jsonio

pytestmark = pytest.mark.slow  # the whole sample scene, rendered

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "samples" / "scenes" / "autumn_street.toml"
SIZE = (960, 540)


@pytest.fixture(scope="module")
def figures(tmp_path_factory) -> dict:
    cfg = scenefile.load_scene(SCENE)
    out = tmp_path_factory.mktemp("sample")
    tracks = export.export(jsonio.read(cfg.patterns_file, "leafusd.patterns"), cfg, out, formats=["usdc"])["tracks"]
    scene = render.read_scene(out / "autumn_street.usdc")
    comp = Compositor(scene, SIZE)
    lengths: dict[int, list[float]] = {k: [] for k in range(len(tracks.depths))}
    in_view = np.zeros(scene.frames, int)
    for card in scene.cards:
        leaf, _, side = card.name.rpartition("_")
        if side not in ("front", "back"):
            continue  # the plate
        corners = np.swapaxes(card.world @ np.c_[card.points, np.ones(4)].T, 1, 2)
        screen, depth = comp.project(corners)
        centre = screen.mean(axis=1)
        shown = card.visible & (np.abs(np.linalg.det(card.world[:, :3, :3])) > 1e-12) & (depth > 0).all(axis=1)
        inside = shown & (centre >= 0).all(axis=1) & (centre[:, 0] < SIZE[0]) & (centre[:, 1] < SIZE[1])
        in_view += inside  # one side of a leaf shows at a time
        if inside.any():
            length = np.linalg.norm(screen[:, 1] - screen[:, 0], axis=-1)
            lengths[int(tracks.layer[tracks.ids.index(leaf)])].append(float(np.median(length[inside])))
    return {"frames": scene.frames, "fps": scene.fps, "in_view": in_view,
            "layer_px": {k: float(np.median(v)) for k, v in lengths.items()}}


def test_near_leaves_are_40_px_and_far_leaves_10_px(figures):
    px = figures["layer_px"]
    assert px[0] >= 40, px
    assert px[max(px)] >= 10, px


def test_at_least_40_leaves_are_in_view_at_every_frame(figures):
    assert figures["frames"] == round(10 * figures["fps"])  # the whole 10 s shot
    assert figures["in_view"].min() >= 40, figures["in_view"].min()
