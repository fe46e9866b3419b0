"""Sprites: the texture bleed under a leaf's cut-out."""

import numpy as np

from leafusd import sprites
from leafusd.files import image, schema

SAMPLES = schema.SCHEMA_DIR.parent / "samples"


def test_bleed_gives_transparent_texels_the_nearest_leaf_colour():
    rgba = image.read_rgba(SAMPLES / "sprites" / "maple_03.png")
    out = sprites.bleed(rgba)
    solid = rgba[..., 3] >= 128
    assert np.array_equal(out[..., 3], rgba[..., 3]) and np.array_equal(out[solid], rgba[solid])
    leaf_colours = {tuple(c) for c in rgba[solid][:, :3]}
    assert all(tuple(c) in leaf_colours for c in out[~solid][::97, :3])
    # next to the cut-out's edge a transparent texel takes the colour of a leaf texel beside it
    ys, xs = np.nonzero(~solid[1:-1, 1:-1] & solid[1:-1, 2:])
    for y, x in zip(ys[:50] + 1, xs[:50] + 1, strict=True):
        beside = [tuple(rgba[y + dy, x + dx, :3]) for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0))
                  if solid[y + dy, x + dx]]
        assert tuple(out[y, x, :3]) in beside
