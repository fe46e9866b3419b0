"""Telling a shadow from an object by the wall's texture or, on a flat wall, by its penumbra, and one object as
one region.

The footage is drawn here, independently of `leafusd.synth`: a wall (flat, or with seeded grain and mortar
lines), an object drawn by supersampling an implicit shape (an ellipse or a leaf) with its own pattern (plain,
stripes, blotches), and a cast shadow that divides the wall's light by a ratio with a Gaussian penumbra.
"""

import cv2
import numpy as np
import pytest

from leafusd import extract, features
from leafusd.extraction import shadow as shadows
from leafusd.files import video

W, H = 240, 200
N = 30  # 4.6 px a frame: any pixel is the object's in fewer than half of the frames, so not the background's
SS = 4  # supersampling of the object's coverage, per axis


def wall(*, textured, colour, seed, level=150.0, grain_rms=0.08):
    """(H, W, 3) float64: a lit wall, flat or with grain (Gaussian-blurred seeded noise, ``grain_rms``) and mortar
    lines."""
    tint = np.array([1.0, 0.93, 0.8]) if colour else np.ones(3)
    img = np.full((H, W), level)
    if textured:
        rng = np.random.default_rng(seed)
        grain = cv2.GaussianBlur(rng.normal(0.0, 1.0, (H, W)), (0, 0), 1.0)
        img = img * (1.0 + grain_rms * grain / grain.std())
        for y in (37, 83, 129, 171):  # mortar: darker lines, 2 px wide
            img[y:y + 2] *= 0.8
        for x in (61, 143, 203):
            img[:, x:x + 2] *= 0.8
    return img[..., None] * tint


def shape(kind, cx, cy, a, b, deg):
    """Coverage (H, W) of the shape and its local coordinates at each subsample: (cov, u, v, inside)."""
    ys, xs = np.mgrid[0:H * SS, 0:W * SS]
    x, y = (xs + 0.5) / SS - cx, (ys + 0.5) / SS - cy
    t = np.radians(deg)
    u, v = x * np.cos(t) - y * np.sin(t), x * np.sin(t) + y * np.cos(t)
    if kind == "ellipse":
        inside = (u / a) ** 2 + (v / b) ** 2 <= 1.0
    else:  # a leaf: pointed at both ends, wider towards one
        s = np.clip(u / a, -1.0, 1.0)
        inside = (np.abs(u) <= a) & (np.abs(v) <= b * (1 - s * s) ** 0.7 * (1 + 0.25 * s))
    return inside, u, v


def down(a):
    return a.reshape(H, SS, W, SS).mean(axis=(1, 3))


def frame(k, *, kind="ellipse", pattern="plain", textured=False, colour=False, shadow=None, seed=0,
          noise=2.0, dark=0.45, grain_rms=0.08, margin_px=1.5):
    """One frame (H, W, 3) uint8 RGB and the object's truth: centroid (2,), area px, half-lengths (a, b).

    ``pattern``: "plain" (the wall's grey times ``dark``), "margin" (1.5 times the wall, its margin on one side
    darker, 1.25, over its outer ``margin_px`` across), "stripes" (across the length, alternately 0.55 and 1.5
    times the wall), "blotches" (a light object with dark blotches at 0.6 of the wall), "dark blotches" (the
    wall's grey times ``dark``, blotches at 0.3 of it). ``shadow``: None, or
    (offset x, offset y, ratio per channel (3,), penumbra sigma px).
    """
    rng = np.random.default_rng(1000 * seed + k)
    cx, cy, a, b, deg = 120 + 12 * np.sin(k / 5), 26 + 4.6 * k, 24.0, 10.0, 20 + 3 * k
    base = wall(textured=textured, colour=colour, seed=seed, grain_rms=grain_rms)
    img = base.copy()
    if shadow is not None:
        ox, oy, ratio, soft = shadow
        s_in = shape(kind, cx + ox, cy + oy, a, b, deg)[0]
        s = cv2.GaussianBlur(down(s_in.astype(float)), (0, 0), soft) if soft > 0 else down(s_in.astype(float))
        img = img * (1 - s[..., None]) + img * np.asarray(ratio) * s[..., None]
    inside, u, v = shape(kind, cx, cy, a, b, deg)
    level = base.mean(axis=(0, 1))
    if pattern == "plain":
        tone = np.full(inside.shape, dark)
    elif pattern == "stripes":
        tone = np.where(np.floor(u / 6.0) % 2 == 0, 0.55, 1.5)
    elif pattern == "margin":  # a light object whose margin is darker on one side, as a leaf's often is
        rim = np.hypot(u / a, v / b) > 1.0 - margin_px / b
        tone = np.where(rim & (v > 0), 1.25, 1.5)
    else:  # "blotches", or "dark blotches": a dark object (``dark``) with darker ones (0.3 of the wall)
        tone = np.full(inside.shape, 1.45 if pattern == "blotches" else dark)
        for bu, bv, br in ((-9, 2, 4.5), (6, -3, 3.5), (14, 3, 3.0)):
            tone[(u - bu) ** 2 + (v - bv) ** 2 <= br * br] = 0.6 if pattern == "blotches" else 0.3
    cov = down(inside.astype(float))
    # the object's own colour: the wall's times its tone, averaged over the pixel's subsamples inside it
    paint = down(np.where(inside, tone, 0.0)) / np.maximum(cov, 1e-9)
    own = paint[..., None] * level * (np.array([0.8, 1.0, 0.7]) if colour and pattern != "plain" else 1.0)
    img = img * (1 - cov[..., None]) + own * cov[..., None]
    img = img + (rng.normal(0, noise, (H, W))[..., None] if not colour else rng.normal(0, noise, img.shape))
    ys, xs = np.mgrid[0:H, 0:W] + 0.5
    area = cov.sum()
    truth = np.array([(cov * xs).sum() / area, (cov * ys).sum() / area])
    return np.clip(img + 0.5, 0, 255).astype(np.uint8), truth, area


def clip(**options):
    made = [frame(k, **options) for k in range(N)]
    frames = np.stack([m[0] for m in made])
    return video.Clip("drawn.avi", frames, 125.0, None), np.stack([m[1] for m in made]), np.array([m[2] for m in made])


def measured(**options):
    c, centres, areas = clip(**options)
    res = extract.extract_clip(c)
    assert res.rejected is None, res.rejected
    (seq,) = res.sequences
    assert res.gaps == [] and list(seq["frames"]) == list(range(N))
    got = np.c_[seq["cx"], seq["cy"]]
    return np.linalg.norm(got - centres, axis=1), seq, areas


# ---------------------------------------------------------------------------------------------- the cue
def _patches(textured, seed=3):
    """A wall crop, and the frame with a shadow (left) and a dark flat object (right) of the same ratio."""
    bg = wall(textured=textured, colour=False, seed=seed)[40:100, 40:200]
    rng = np.random.default_rng(seed)
    img = bg.copy()
    img[10:50, 10:70] *= 0.55
    img[10:50, 90:150] = 0.55 * bg.mean()
    img += rng.normal(0, 2.0, img.shape[:2])[..., None]
    return img.astype(np.float32), np.round(bg).astype(np.float32)


def test_texture_tells_a_shadow_from_a_dark_object_on_a_textured_wall():
    img, bg = _patches(textured=True)
    informative, wall_ = shadows.texture_cue(img, bg, sigma=2.0)
    # the shadow keeps the wall's texture: its windows are judged and show it (the 3-sigma test misses a few)
    assert informative[14:46, 14:66].mean() > 0.9 and wall_[14:46, 14:66].mean() > 0.9
    # the object never shows it; where the wall's grain under it is smooth over 5 px, it is not judged (about half)
    assert wall_[14:46, 94:146].sum() == 0 and informative[14:46, 94:146].mean() > 0.3
    changed = np.abs(img - bg).mean(axis=2) > 10
    shadow = shadows.shadow_pixels(img, bg, changed, grey=True, sigma=2.0)
    # the texture takes the judged pixels out of the object (bar a few the 3x3 median fills among unjudged ones);
    # the rest is left to the region (Segmenter.regions)
    assert shadow[13:47, 13:67].mean() > 0.98 and shadow[14:46, 94:146][informative[14:46, 94:146]].mean() < 0.05


def test_a_faint_grain_is_judged_by_wider_windows_and_only_says_object():
    # a grain of 4% (6 DN) under noise of 2 DN: the 5x5 window cannot tell a shadow of 0.55 from an object, the
    # wider ones can, and the dark object is judged by them; the shadow keeps the wall's texture and is never
    # called an object (the wide windows cannot say "wall", so it is left to the ratio, which says shadow)
    bg0 = wall(textured=True, colour=False, seed=3, grain_rms=0.04)[40:100, 40:200]
    rng = np.random.default_rng(3)
    img = bg0.copy()
    img[10:50, 10:70] *= 0.55
    img[10:50, 90:150] = 0.55 * bg0.mean()
    img = (img + rng.normal(0, 2.0, img.shape[:2])[..., None]).astype(np.float32)
    bg = np.round(bg0).astype(np.float32)
    obj, shade = (slice(14, 46), slice(94, 146)), (slice(10, 50), slice(10, 70))
    changed = np.abs(img - bg).mean(axis=2) > 10
    informative, _ = shadows.texture_cue(img, bg, sigma=2.0)  # without the changed pixels: the 5x5 window alone
    assert informative[obj].mean() < 0.3
    informative, wall_ = shadows.texture_cue(img, bg, sigma=2.0, changed=changed)
    assert informative[obj].mean() > 0.9 and not wall_[obj].any()
    shadow = shadows.shadow_pixels(img, bg, changed, grey=True, sigma=2.0)
    # the whole shadow, its sharp rim too (a wide window there would reach the lit wall across the step)
    assert shadow[obj].mean() < 0.05 and shadow[shade].mean() > 0.99


def test_wider_windows_call_a_shadow_over_a_faint_grain_an_object_no_more_often_than_their_bound():
    # a shadow everywhere over a faint grain, and over a wall whose only texture is the background's own noise
    # (a median of few frames): what the wide windows call an object is rarer than 1 pixel in 740
    rng = np.random.default_rng(7)
    for grain in (0.04, 0.0):
        bg0 = wall(textured=grain > 0, colour=False, seed=7, grain_rms=grain)
        bg = (bg0 + rng.normal(0, 2.0 / np.sqrt(2), bg0.shape[:2])[..., None]).astype(np.float32)
        img = (bg0 * 0.6 + rng.normal(0, 2.0 / np.sqrt(2), bg0.shape[:2])[..., None]).astype(np.float32)
        informative, wall_ = shadows.texture_cue(img, bg, sigma=2.0, changed=np.ones(img.shape[:2], bool))
        assert (informative & ~wall_).mean() < 1 / 740, grain


def test_a_flat_wall_is_not_judged_by_texture():
    img, bg = _patches(textured=False)
    informative, wall_ = shadows.texture_cue(img, bg, sigma=2.0)
    assert not informative.any() and not wall_.any()


def test_the_texture_cue_fails_shadows_no_more_often_than_its_derivation_says():
    # pure noise on a textured wall, a shadow everywhere: the 3-sigma test rejects about 1 pixel in 740
    bg = np.round(wall(textured=True, colour=False, seed=5)).astype(np.float32)
    rng = np.random.default_rng(5)
    img = (bg * 0.6 + rng.normal(0, 2.0, bg.shape[:2])[..., None]).astype(np.float32)
    informative, wall_ = shadows.texture_cue(img, bg, sigma=2.0)
    missed = 1.0 - wall_[informative].mean()
    assert informative.mean() > 0.9 and missed < 0.01


# ---------------------------------------------------------------------------------------------- clips
def _true_theta(k):
    """The principal angle (degrees, as the features give it) of frame k's object, from its exact coverage."""
    cx, cy, a, b, deg = 120 + 12 * np.sin(k / 5), 26 + 4.6 * k, 24.0, 10.0, 20 + 3 * k
    cov = down(shape("ellipse", cx, cy, a, b, deg)[0].astype(float))
    return features.alpha_features(cov)["theta"]


@pytest.mark.slow
def test_a_margin_darker_on_one_side_does_not_turn_the_axis():
    # the margin is wholly the object's, but it is measured against the blade's contrast nearby: it reads as
    # partly covered along the whole of that side alike, which moves the centroid (0.4 px) and leaves the axis.
    # A coverage that took the margin's own colour in some places and the blade's in others (where the pixel grid
    # leaves no wholly covered margin pixel) would turn it (0.4 degrees)
    _, seq, _ = measured(pattern="margin", noise=1.0)
    turn = np.array([(t - _true_theta(k) + 90.0) % 180.0 - 90.0 for k, t in
                     zip(seq["frames"], seq["theta"], strict=True)])
    assert np.median(np.abs(turn)) <= 0.15 and np.abs(turn).max() <= 0.4
    assert abs(np.median(seq["l2"]) - 20.0) <= 0.5 and abs(np.median(seq["l1"]) - 48.0) <= 0.5


@pytest.mark.parametrize("margin_px", [1.0, 2.0, 3.0])
def test_a_margin_shaded_on_one_side_is_not_taken_for_motion_blur(margin_px):
    # the frames are not blurred; a margin shaded on one side widens the edges there, which passed for smear as
    # long as the frame's whole motion (exposures 0.55, 0.95 and 1 were estimated)
    c, _, _ = clip(pattern="margin", noise=1.0, margin_px=margin_px)
    assert extract.extract_clip(c).exposure == {"value": 0.0, "estimated": True, "frames": 0}


@pytest.mark.parametrize("pattern", ["plain", "dark blotches"])
@pytest.mark.slow
def test_a_dark_object_on_a_faintly_grained_wall_is_whole(pattern):
    # the grain (4%, 6 DN under 2 DN of noise) is too faint for the 5x5 texture window and the object's ratio
    # (0.45) a shadow's: only the wider windows see that the wall's grain is gone under it
    err, seq, _ = measured(textured=True, grain_rms=0.04, pattern=pattern, dark=0.45, seed=4)
    assert np.median(err) <= 0.3 and err.max() <= 1.0
    assert abs(np.median(seq["l1"]) - 48.0) <= 1.5 and abs(np.median(seq["l2"]) - 20.0) <= 1.5


@pytest.mark.parametrize("textured", [False, True], ids=["flat-wall", "textured-wall"])
@pytest.mark.slow
def test_a_dark_object_on_a_grey_wall_is_found_in_every_frame(textured):
    err, seq, areas = measured(textured=textured, dark=0.45)
    assert np.median(err) <= 0.3 and err.max() <= 1.0
    # its length and width (2a = 48, 2b = 20 px) come out whole, not eaten as shadow
    assert abs(np.median(seq["l1"]) - 48.0) <= 1.5 and abs(np.median(seq["l2"]) - 20.0) <= 1.5


@pytest.mark.parametrize("kind", ["ellipse", "leaf"])
@pytest.mark.parametrize("textured, colour", [
    (False, False), (True, False), (False, True), (True, True)],
    ids=["flat-grey", "textured-grey", "flat-colour", "textured-colour"])
@pytest.mark.slow
def test_a_striped_object_is_one_region(kind, textured, colour):
    err, seq, _ = measured(kind=kind, pattern="stripes", textured=textured, colour=colour, seed=1)
    assert np.median(err) <= 0.6 and err.max() <= 2.0


@pytest.mark.parametrize("textured, colour", [
    (False, False), (True, False), (True, True)], ids=["flat-grey", "textured-grey", "textured-colour"])
@pytest.mark.slow
def test_a_blotched_object_is_one_region(textured, colour):
    err, seq, _ = measured(kind="leaf", pattern="blotches", textured=textured, colour=colour, seed=2)
    assert np.median(err) <= 0.5 and err.max() <= 1.5


@pytest.mark.parametrize("colour", [False, True], ids=["grey", "colour"])
@pytest.mark.slow
def test_a_touching_shadow_on_a_textured_wall_is_not_the_object(colour):
    # a dark object and its shadow, touching: only the wall's texture tells them apart in grey
    ratio = [0.62, 0.66, 0.74] if colour else [0.65] * 3
    err, seq, _ = measured(textured=True, colour=colour, dark=0.4, shadow=(8.0, 6.0, ratio, 1.5), seed=3)
    assert np.median(err) <= 0.4 and err.max() <= 1.5
    assert abs(np.median(seq["l2"]) - 20.0) <= 1.5


@pytest.mark.parametrize("colour", [False, True], ids=["grey", "colour"])
@pytest.mark.slow
def test_a_detached_shadow_lit_by_the_room_is_not_a_second_object(colour):
    # the shadow's ratio is not the same in every channel (the room's other light fills it)
    ratio = [0.55, 0.62, 0.75] if colour else [0.6] * 3
    err, seq, _ = measured(textured=True, colour=colour, pattern="blotches", kind="leaf",
                           shadow=(-40.0, 20.0, ratio, 2.0), seed=4)
    assert np.median(err) <= 0.4 and err.max() <= 1.5


# ---------------------------------------------------------------------------------------------- the edge cue
@pytest.mark.parametrize("soft", [1.0, 2.0])
@pytest.mark.slow
def test_a_penumbra_tells_a_touching_shadow_from_a_dark_object_on_a_flat_grey_wall(soft):
    # no texture: the shadow's gradual edge (its penumbra, sigma 1-2 px) against the object's sharp one
    err, seq, _ = measured(textured=False, dark=0.3, shadow=(8.0, 6.0, [0.65] * 3, soft), seed=3)
    assert np.median(err) <= 0.4 and err.max() <= 1.0
    assert abs(np.median(seq["l2"]) - 20.0) <= 1.0 and abs(np.median(seq["l1"]) - 48.0) <= 1.0


def _edge_scene(soft):
    """A flat wall (ratio 1), a lit square (ratio 1.5, sharp) and beside it, touching, a dark band (0.6) whose
    outer edge is blurred by ``soft`` px; the ratio image and the masks."""
    rng = np.random.default_rng(11)
    r = np.ones((60, 80))
    r[15:45, 15:40] = 1.5
    band = np.zeros((60, 80))
    band[15:45, 40:52] = 1.0
    if soft > 0:
        band = cv2.GaussianBlur(band, (0, 0), soft)
        band[15:45, 40:44] = 1.0  # the side against the object stays the object's sharp edge
        band[:, :40] = 0.0
    r = r - 0.4 * band + rng.normal(0, 0.01, r.shape)
    changed = np.abs(r - 1.0) > 0.08
    lit, dark = changed & (r > 1.0), changed & (r < 1.0)
    return r.astype(np.float32), lit, dark, ~changed


@pytest.mark.parametrize("soft, is_shadow", [(0.0, False), (2.0, True)])
def test_edge_pieces_judge_a_piece_by_its_edge_against_the_objects(soft, is_shadow):
    r, lit, dark, wall_ = _edge_scene(soft)
    sharp, soft_ = shadows.edge_pieces(dark, lit, wall_, r)
    assert (soft_ if is_shadow else sharp)[dark].all() and not (sharp if is_shadow else soft_).any()
    # the steepness is the inverse of the width: a 2-px penumbra falls at most 1 / (2·sqrt(2π)) = 0.2 a px
    q = shadows.edge_steepness(r, dark, wall_, exclude=lit)[0]
    if is_shadow:
        assert 0.12 <= np.median(q) <= 0.25
    else:
        assert np.median(q) >= 0.6


@pytest.mark.slow
def test_a_dark_object_with_darker_blotches_on_a_flat_grey_wall_is_whole():
    # all of it passes the shadow's ratio test but the blotches (below SHADOW_DARKEST): no cue says shadow, and
    # what could be one outnumbers the rest, so the region stays whole
    err, seq, _ = measured(kind="leaf", pattern="dark blotches", dark=0.5, seed=6)
    assert np.median(err) <= 0.3 and err.max() <= 1.0
    assert abs(np.median(seq["l1"]) - 48.0) <= 1.5
