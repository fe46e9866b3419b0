"""Extraction under what a real shoot adds: shadows, flicker, shake, motion blur, a second moving object,
a picture that is only partly wall. Footage from `leafusd synth` uses the tests' seed and other strengths than
bench/extract_accuracy.py; the stages are also tested on footage drawn here, with their own edge profiles."""

import cv2
import numpy as np
import pytest

from leafusd import evaluate, extract, synth
from leafusd.files import video

from .conftest import TEST_SEED, run_cli
from .test_extract import H, W, ellipse, falling, make_frames, write

#: the issue's targets for real conditions (medians), and the tracked share
REAL = {"theta": 1.0, "l1": 1.5, "l2": 1.5, "cx": 1.0, "cy": 1.0, "dx": 0.4, "dy": 0.4}


def _accuracy(tmp_path, *, fps=125.0, conditions="clean", **overrides):
    truth = synth.synthesize(tmp_path, clips=2, seed=TEST_SEED, jobs=2, fps=fps,
                             conditions=synth.make_conditions(conditions, **overrides))
    doc = extract.extract([tmp_path], jobs=2)
    return evaluate.summary(doc, truth), doc


@pytest.mark.parametrize("options", [
    {"color": True, "shadow": True},
    {"shadow": True},
    {"flicker": 0.08},
    {"shake": 1.2},
    {"fps": 60.0, "exposure": 0.3},
    {"conditions": "real"},
], ids=["shadow-colour", "shadow-grey", "flicker", "shake", "motion-blur-60fps", "real"])
@pytest.mark.slow
def test_real_conditions_meet_the_targets(tmp_path, options):
    table, doc = _accuracy(tmp_path, **options)
    assert not doc["rejected"]
    for k, target in REAL.items():
        assert table[k]["median"] <= target, (k, table[k])
    assert table["tracked"]["fraction"] >= 0.95


# ------------------------------------------------------------------------------------------- the stages
def _wall(rng, h=H, w=W):
    """A lit wall with a few marks: enough texture to register against, as a real wall has."""
    y, x = np.mgrid[0:h, 0:w]
    wall = 80.0 * (1.0 + 0.1 * (x / w - 0.5)) * (1.0 - 0.15 * ((y / h - 0.5) ** 2))
    img = np.repeat(wall[..., None], 3, axis=2)
    for _ in range(8):
        cx, cy, r = rng.uniform(10, w - 10), rng.uniform(10, h - 10), rng.uniform(2, 5)
        img *= 1.0 - 0.3 * np.clip(r - np.hypot(x - cx, y - cy), 0, 1)[..., None]
    return img


def test_registration_finds_subpixel_shifts_despite_gain_and_the_object():
    rng = np.random.default_rng(3)
    base = _wall(rng, 200, 240)
    reg = extract.Registration(cv2.cvtColor(base.astype(np.float32), cv2.COLOR_RGB2GRAY))
    for true in ([0.37, -1.21], [-2.4, 0.8], [0.0, 0.0]):
        img = extract.shift_image(base.astype(np.float32), np.array(true)) * 1.07  # and 7% brighter
        a = synth.polygon_coverage(ellipse(120, 90, 30, 14, 25), 240, 200)[..., None]
        img = img * (1 - a) + 200.0 * a + rng.normal(0, 1.5, img.shape)
        got = reg(cv2.cvtColor(img.astype(np.float32), cv2.COLOR_RGB2GRAY))
        np.testing.assert_allclose(got, true, atol=0.05)


@pytest.mark.slow
def test_a_tripod_clip_is_not_registered(footage):
    clip = video.read_clip(footage / "clip_000.mp4")
    bg = extract.median_background(clip.frames)
    shifts, same = extract.camera_shifts(clip.frames, bg, conversion=cv2.COLOR_RGB2GRAY, samples=15)
    assert shifts is None and same is bg


@pytest.mark.slow
def test_shaken_clip_is_registered_to_the_median_camera_position(tmp_path):
    truth = synth.synthesize(tmp_path, clips=1, seed=TEST_SEED, conditions=synth.make_conditions(shake=1.5))
    capture = __import__("json").loads((tmp_path / "capture.json").read_text())
    want = np.array(capture["clips"][0]["conditions"]["shake"]["shifts_px"])
    clip = video.read_clip(tmp_path / truth["sequences"][0]["source"])
    bg = extract.median_background(clip.frames)
    got, _ = extract.camera_shifts(clip.frames, bg, conversion=cv2.COLOR_RGB2GRAY, samples=15)
    assert got is not None
    err = np.abs(got - want)
    assert np.median(err) <= 0.1 and err.max() <= 0.5


def test_frame_gain_is_the_walls_not_the_objects():
    rng = np.random.default_rng(4)
    bg = np.round(_wall(rng))  # a median background is integer
    a = synth.polygon_coverage(ellipse(120, 100, 40, 20, 10), W, H)[..., None]
    frame = (bg * [1.08, 1.05, 0.97]) * (1 - a) + 230.0 * a + rng.normal(0, 1.5, bg.shape)
    gain = extract.frame_gain(np.clip(frame + 0.5, 0, 255).astype(np.uint8), bg.astype(np.uint8))
    np.testing.assert_allclose(gain, [1.08, 1.05, 0.97], atol=0.004)


@pytest.mark.slow
def test_flicker_counts_as_no_motion(tmp_path):
    # 10% frame-to-frame flicker: without the gain, every frame would be one large moving region
    rng = np.random.default_rng(5)
    frames = make_frames(50, falling).astype(np.float64)
    gains = 1.0 + 0.1 * np.sin(np.arange(50) * 2.3)
    frames = np.clip(frames * gains[:, None, None, None] + rng.normal(0, 0.5, frames.shape), 0, 255)
    doc = extract.extract([write(tmp_path / "flicker.avi", frames.astype(np.uint8))])
    clean = extract.extract([write(tmp_path / "clean.avi", make_frames(50, falling))])
    assert doc["clips"][0]["gaps"] == []
    for k in ("cx", "cy", "l1", "l2"):
        np.testing.assert_allclose(doc["sequences"][0][k], clean["sequences"][0][k], atol=0.5)


def test_shadow_pixels_keep_the_walls_hue_and_the_object_does_not():
    rng = np.random.default_rng(6)
    wall = np.ones((60, 80, 3), np.float32) * [90.0, 70.0, 60.0]
    img = wall.copy()
    img[10:50, 5:35] *= 0.65  # a shadow: 35% of the light gone in every channel
    img[10:50, 40:75] = [200.0, 170.0, 40.0]  # a yellow leaf
    img[10:50, 40:75] *= 0.5  # a dark leaf still has its own hue
    img += rng.normal(0, 1.0, img.shape).astype(np.float32)
    changed = np.abs(img - wall).mean(axis=2) > 6
    shadow = extract.shadow_pixels(img, wall, changed, grey=False, sigma=1.0)
    assert shadow[12:48, 7:33].all() and not shadow[:, 38:].any()
    # in grey only the luminance ratio is left: a dark leaf of the wall's hue cannot be told from a shadow
    grey = lambda a: np.repeat(a.mean(axis=2, keepdims=True), 3, axis=2)  # noqa: E731
    shadow = extract.shadow_pixels(grey(img), grey(wall), changed, grey=True, sigma=1.0)
    assert shadow[12:48, 7:33].all()


@pytest.mark.slow
def test_a_cast_shadow_touching_the_leaf_is_not_measured(tmp_path):
    rng = np.random.default_rng(7)

    def frame(k):
        poly = falling(k)[0]
        img = np.ones((H, W, 3)) * [95.0, 80.0, 70.0]
        shade = cv2.GaussianBlur(synth.polygon_coverage(poly + [9.0, 6.0], W, H), (0, 0), 1.5)
        img *= 1.0 - 0.4 * shade[..., None]  # soft shadow, 40% dark, offset so that it touches the leaf
        a = synth.polygon_coverage(poly, W, H)[..., None]
        img = img * (1 - a) + np.array([60.0, 150.0, 40.0]) * a
        return np.clip(img + rng.normal(0, 1.2, img.shape) + 0.5, 0, 255).astype(np.uint8)

    frames = np.stack([frame(k) for k in range(50)])
    doc = extract.extract([write(tmp_path / "shadow.avi", frames)])
    seq = doc["sequences"][0]
    want = [synth.polygon_features(falling(k)[0]) for k in seq["frames"]]
    for key, tol in (("cx", 0.3), ("cy", 0.3), ("l1", 1.0), ("l2", 1.0)):
        err = np.abs(np.array(seq[key]) - [w[key] for w in want])
        assert np.median(err) <= tol / 2 and err.max() <= tol * 2, key


@pytest.mark.slow
def test_a_second_object_crossing_costs_only_the_frames_where_they_meet(tmp_path):
    def shapes(k, n=48):  # a second leaf comes in from the right, crosses the first and leaves on the left
        return [ellipse(120 + 15 * np.sin(k / 6), 30 + 2.5 * k, 18, 8, 20 + 2 * k, n=n),  # falling(k)
                ellipse(290 - 7.0 * k, 30 + 2.5 * k + 10, 14, 7, -30, n=n)]

    def apart(k):  # how far apart the two outlines are (px, < 0 where they overlap), by geometry
        a, b = (p.astype(np.float32).reshape(-1, 1, 2) for p in shapes(k, n=400))
        return -max(max(cv2.pointPolygonTest(q, (float(x), float(y)), True) for x, y in p.reshape(-1, 2))
                    for p, q in ((a, b), (b, a)))

    doc = extract.extract([write(tmp_path / "cross.avi", make_frames(50, shapes))])
    (clip,) = doc["clips"]
    dropped = {k for g in clip["gaps"] for k in range(g["start"], g["end"] + 1)}
    separation = {k: apart(k) for k in range(50)}
    # every frame where they overlap is dropped, and only those and frames where they come within the 3x3
    # grouping's reach (2 px) and the soft rims' (a pixel either side), a frame either side of those at most
    touching = {k for k, d in separation.items() if d <= 0}
    near = {k for k, d in separation.items() if d <= 3.0}
    assert touching and touching <= dropped, (sorted(touching), sorted(dropped))
    assert dropped <= {j for k in near for j in (k - 1, k, k + 1)}, (sorted(near), sorted(dropped))
    assert {g["reason"] for g in clip["gaps"]} <= {"merged", "ambiguous", "short"}
    for seq in doc["sequences"]:  # every tracked frame measures the first leaf, never the other
        want = np.array([synth.polygon_features(falling(k)[0])["cx"] for k in seq["frames"]])
        np.testing.assert_allclose(seq["cx"], want, atol=0.3)


@pytest.mark.slow
def test_a_hand_that_releases_the_leaf_is_not_tracked(tmp_path):
    truth = synth.synthesize(tmp_path, clips=2, seed=TEST_SEED, conditions=synth.make_conditions(intruder=True))
    doc = extract.extract([tmp_path])
    table = evaluate.summary(doc, truth)
    assert table["tracked"]["fraction"] >= 0.9
    assert table["cx"]["p95"] <= 1.0 and table["l1"]["median"] <= 1.0


# ------------------------------------------------------------------------------------------- the picture
def _distracted(n=50):
    """Frames with the falling leaf and, left of x = 40, something else that moves (a door, a pet)."""
    frames = make_frames(n, lambda k: falling(k) + [ellipse(20, 40 + 3 * k, 10, 10, 0)])
    return frames


@pytest.mark.slow
def test_roi_leaves_out_what_moves_outside_it(tmp_path):
    path = write(tmp_path / "door.avi", _distracted())
    clean = extract.extract([write(tmp_path / "clean.avi", make_frames(50, falling))])["sequences"][0]
    got = extract.extract([path], roi=(48, 0, W - 48, H))
    (seq,) = got["sequences"]
    assert seq["frame_size"] == [W, H]  # full-frame coordinates
    for k in ("cx", "cy", "l1", "l2"):
        np.testing.assert_allclose(seq[k], clean[k], atol=0.05)


@pytest.mark.slow
def test_mask_leaves_out_what_moves_outside_it(tmp_path):
    path = write(tmp_path / "door.avi", _distracted())
    mask = np.full((H, W), 255, np.uint8)
    mask[:, :45] = 0
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    clean = extract.extract([write(tmp_path / "clean.avi", make_frames(50, falling))])["sequences"][0]
    got = extract.extract([path], mask=extract.read_mask(tmp_path / "mask.png"))
    (seq,) = got["sequences"]
    for k in ("cx", "cy", "l1", "l2"):
        np.testing.assert_allclose(seq[k], clean[k], atol=0.05)


@pytest.mark.slow
def test_an_object_touching_the_mask_is_left_out(tmp_path):
    mask = np.full((H, W), 255, np.uint8)
    mask[120:, :] = 0  # the floor: the leaf reaches it around frame 30
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    r = run_cli("extract", str(write(tmp_path / "fall.avi", make_frames(50, falling))), "-o",
                str(tmp_path / "f.json"), "--mask", str(tmp_path / "mask.png"), "--quiet")
    assert r.returncode == 0, r.stderr
    doc = __import__("json").loads((tmp_path / "f.json").read_text())
    assert doc["clips"][0]["gaps"][0]["reason"] == "border"


def test_bad_roi_and_mask_are_clear(tmp_path):
    path = write(tmp_path / "c.avi", make_frames(20, falling))
    r = run_cli("extract", str(path), "-o", str(tmp_path / "f.json"), "--roi", "0,0,10")
    assert r.returncode == 2 and "--roi: must be X,Y,W,H" in r.stderr
    r = run_cli("extract", str(path), "-o", str(tmp_path / "f.json"), "--exposure", "1.5")
    assert r.returncode == 2 and "error: --exposure is a share of the frame interval, from 0 to 1; got 1.5" in r.stderr
    doc = extract.extract([path], roi=(100, 0, 200, 200))
    assert "the ROI 200x200+100+0 does not fit in the 240x200 video" in doc["rejected"][0]["reason"]
    r = run_cli("extract", str(path), "-o", str(tmp_path / "f.json"), "--mask", str(tmp_path / "none.png"))
    assert r.returncode == 2 and "none.png: no such mask image" in r.stderr and "Traceback" not in r.stderr
    cv2.imwrite(str(tmp_path / "small.png"), np.full((10, 10), 255, np.uint8))
    doc = extract.extract([path], mask=extract.read_mask(tmp_path / "small.png"))
    assert "the mask is 10x10, the video 240x200" in doc["rejected"][0]["reason"]


@pytest.mark.parametrize("option, problem", [
    (("--mask", "{tmp}/small.png"), "c.avi: the mask is 10x10, the video 240x200"),
    (("--roi", "100,0,200,200"), "c.avi: the ROI 200x200+100+0 does not fit in the 240x200 video"),
    (("--roi", "300,300,20,20"), "c.avi: the ROI 20x20+300+300 does not fit in the 240x200 video"),
    ((), "still.avi: no moving object found in 20 of 20 frames; no sequence left"),
], ids=["mask-size", "roi-past-the-edge", "roi-outside", "no-object"])
def test_bad_input_at_the_command_line_is_named_and_writes_nothing(tmp_path, option, problem):
    # a mask of the wrong size, an ROI outside the frame, a clip with no object at all: exit 2, the clip and the
    # problem named on stderr, no traceback, and no features file
    clip = write(tmp_path / ("still.avi" if not option else "c.avi"),
                 make_frames(20, (lambda k: []) if not option else falling))
    cv2.imwrite(str(tmp_path / "small.png"), np.full((10, 10), 255, np.uint8))
    out = tmp_path / "f.json"
    r = run_cli("extract", str(clip), "-o", str(out), *(o.format(tmp=tmp_path) for o in option))
    assert r.returncode == 2
    assert problem in r.stderr.replace(str(tmp_path) + "/", "")
    assert "no input gave a usable sequence; nothing written" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


# ------------------------------------------------------------------------------------------- the overlay
@pytest.mark.slow
def test_overlay_draws_the_outline_where_the_features_say(tmp_path):
    path = write(tmp_path / "leaf.avi", make_frames(40, falling))
    r = run_cli("extract", str(path), "-o", str(tmp_path / "f.json"), "--overlay", str(tmp_path / "ov"),
                "--quiet")
    assert r.returncode == 0, r.stderr
    ov = video.read_clip(tmp_path / "ov" / "leaf.mp4")
    assert ov.frames.shape == (40, H, W, 3) and ov.fps == 125.0
    seq = __import__("json").loads((tmp_path / "f.json").read_text())["sequences"][0]
    for k in (5, 20, 35):
        img = ov.frames[k].astype(int)
        green = (img[..., 1] - img[..., 0] > 50) & (img[..., 1] - img[..., 2] > 50)  # the outline's colour
        ys, xs = np.nonzero(green)
        assert len(xs) > 30
        # the drawn outline lies on the leaf's edge
        outline = falling(k)[0]
        d = cv2.pointPolygonTest(outline.astype(np.float32).reshape(-1, 1, 2), (float(xs[0]), float(ys[0])), True)
        assert abs(d) <= 2.0
        dist = [abs(cv2.pointPolygonTest(outline.astype(np.float32).reshape(-1, 1, 2), (x + 0.5, y + 0.5), True))
                for x, y in zip(xs, ys, strict=True)]
        assert np.median(dist) <= 1.0
        # and goes all round it (the box and the axis are drawn over parts of it; an anti-aliased line 1 px
        # wide through pixel centres, and the codec's bleed, reach 2.5 px past the edge)
        lo, hi = outline.min(axis=0), outline.max(axis=0)
        np.testing.assert_allclose([xs.min(), ys.min()], lo, atol=2.5)
        np.testing.assert_allclose([xs.max() + 1, ys.max() + 1], hi, atol=2.5)
        assert lo[0] - 1 <= seq["cx"][k] <= hi[0] + 1


# ------------------------------------------------------------------------------------------- found in review
def test_a_dark_object_over_its_own_shadow_does_not_crash(tmp_path):
    # the region is all shadow once the shadow is taken out in some frames: those frames are left out
    rng = np.random.default_rng(49)
    wall, ratio = rng.uniform(60, 200, 3), np.array([0.54285414, 0.65755181, 0.66464489])
    frames = np.empty((25, 140, 160, 3), np.uint8)
    for k in range(25):
        img = np.ones((140, 160, 3)) * wall
        cx, cy = 80 + 10 * np.sin(k / 5), 30 + 3 * k
        s = synth.polygon_coverage(ellipse(cx - 5.44, cy - 5.12, 18.5, 7.7, 20 + 3 * k), 160, 140)[..., None]
        img = img * (1 - s) + img * 0.603 * s
        o = synth.polygon_coverage(ellipse(cx, cy, 15.4, 6.9, 20 + 3 * k), 160, 140)[..., None]
        img = img * (1 - o) + wall * ratio * o + rng.normal(0, 2.9, img.shape)
        frames[k] = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    r = run_cli("extract", str(write(tmp_path / "dark.avi", frames)), "-o", str(tmp_path / "f.json"), "--quiet")
    assert r.returncode in (0, 2) and "internal error" not in r.stderr and "Traceback" not in r.stderr


def test_a_colour_leaf_on_a_neutral_wall_is_not_a_shadow(tmp_path):
    # a colour camera before a grey wall: its frames are not grey, so the shadow test uses the colour
    rng = np.random.default_rng(0)
    frames = np.empty((30, H, W, 3), np.uint8)
    for k in range(30):
        a = synth.polygon_coverage(falling(k)[0], W, H)[..., None]
        img = 128.0 * (1 - a) + np.array([60.0, 110.0, 40.0]) * a + rng.normal(0, 1.0, (H, W, 3))
        frames[k] = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    doc = extract.extract([write(tmp_path / "neutral.avi", frames)])
    assert not doc["rejected"] and doc["clips"][0]["gaps"] == []
    assert extract.is_grey(np.repeat(frames[0, ..., 1:2], 3, axis=2)) and not extract.is_grey(frames[0])


def test_masks_from_paint_programs(tmp_path):
    # an opaque alpha channel says nothing, so the grey level marks the wall; a JPEG's grey edge is halved
    rgba = np.zeros((H, W, 4), np.uint8)
    rgba[:, W // 2:, :3] = 255
    rgba[..., 3] = 255
    cv2.imwrite(str(tmp_path / "opaque.png"), rgba)
    np.testing.assert_array_equal(extract.read_mask(tmp_path / "opaque.png") >= 128, rgba[..., 0] > 0)
    cv2.imwrite(str(tmp_path / "m.jpg"), rgba[..., :3], [cv2.IMWRITE_JPEG_QUALITY, 90])
    got = extract.read_mask(tmp_path / "m.jpg") >= 128
    assert np.mean(got != (rgba[..., 0] > 0)) < 0.002
    path = write(tmp_path / "c.avi", make_frames(20, falling))
    only_right = np.zeros((H, W), np.uint8)
    only_right[:, 200:] = 255
    doc = extract.extract([path], mask=only_right, roi=(0, 0, 150, H))
    assert doc["rejected"][0]["reason"] == "the mask leaves fewer than 256 wall pixels inside the ROI"


@pytest.mark.parametrize("chroma, ratio, tol", [
    (extract.SHADOW_CHROMA, [0.6, 0.6, 0.6], 0.3),  # lamp and room of one colour
    (0.3, [0.58, 0.62, 0.7], 0.3),  # the sky fills a shadow with bluer light: --shadow-chroma 0.3
])
@pytest.mark.slow
def test_shadow_chroma_tolerance(tmp_path, chroma, ratio, tol):
    rng = np.random.default_rng(8)
    wall = np.array([150.0, 140.0, 120.0])
    frames, polys = np.empty((30, H, W, 3), np.uint8), []
    for k in range(30):
        cx, cy = 110 + 10 * np.sin(k / 5), 40 + 3 * k
        s = cv2.GaussianBlur(synth.polygon_coverage(ellipse(cx + 10, cy + 8, 18, 8, 20), W, H), (0, 0), 1.5)
        img = np.ones((H, W, 3)) * wall
        img = img * (1 - s[..., None]) + img * np.array(ratio) * s[..., None]
        polys.append(ellipse(cx, cy, 18, 8, 20))
        a = synth.polygon_coverage(polys[-1], W, H)[..., None]
        img = img * (1 - a) + np.array([220.0, 190.0, 40.0]) * a + rng.normal(0, 1.5, img.shape)
        frames[k] = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    doc = extract.extract([write(tmp_path / "c.avi", frames)], shadow_chroma=chroma)
    (seq,) = doc["sequences"]
    err = [abs(seq["l2"][j] - synth.polygon_features(polys[k])["l2"]) for j, k in enumerate(seq["frames"])]
    assert len(err) == 30 and np.median(err) <= tol
