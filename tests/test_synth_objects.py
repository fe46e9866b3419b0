"""Hard footage from the synthesizer: textured and toned objects, textured walls, shadows cast by geometry, the hard
preset. Each option is measured on the pixels it makes."""

import json
from functools import cache

import cv2
import numpy as np
import pytest

from leafusd import physics, synth
from leafusd.errors import InputError
from leafusd.features import polygon_moments
from leafusd.files import jsonio
from leafusd.synth import appearance as objects

from .conftest import run_cli

SMALL = (160, 140)
MID = (320, 280)  # a leaf of about 50 px: its texture has pixels to show on


def clip(seed: int = 5, i: int = 0, size: tuple[int, int] = SMALL, kind: str = "leaf", preset: str = "clean",
         **options):
    """(frames, outlines, capture params, truth sequence) of one clip rendered in memory."""
    return synth.clip_frames(i, seed=seed, size=size, kind=kind,
                             conditions=synth.make_conditions(preset, **options))


@cache
def plain_clip(kind: str, size: tuple[int, int] = MID):
    """A clip without any appearance option, kept for the tests that compare with it."""
    return clip(size=size, kind=kind)


def inside(outline, size: tuple[int, int], erode: int = 0) -> np.ndarray:
    """Pixels wholly inside an outline, eroded by ``erode`` px (off the anti-aliased and motion-blurred rim)."""
    m = (synth.polygon_coverage(outline, *size) > 0.999).astype(np.uint8)
    return cv2.erode(m, np.ones((2 * erode + 1,) * 2, np.uint8)) > 0 if erode else m > 0


def near(outline, size: tuple[int, int], grow: int) -> np.ndarray:
    """Pixels touched by an outline, grown by ``grow`` px."""
    m = (synth.polygon_coverage(outline, *size) > 0).astype(np.uint8)
    return cv2.dilate(m, np.ones((2 * grow + 1,) * 2, np.uint8)) > 0


@pytest.fixture(scope="module")
def clean():
    return clip()


@pytest.mark.parametrize("options", [
    {"texture": "veins"}, {"texture": "stripes", "texture_contrast": 0.8}, {"texture": "blotches"},
    {"tone": 0.4, "wall_level": 180}, {"wall_texture": 0.3}, {"light_angle": 40, "wall_distance": 0.2},
    {"preset": "hard"},
])
def test_appearance_leaves_motion_and_truth_alone(options, clean):
    frames, outlines, params, seq = clip(**options)
    assert np.array_equal(outlines, clean[1]) and seq == clean[3]
    assert {k: v for k, v in params.items() if k != "conditions"} == \
        {k: v for k, v in clean[2].items() if k != "conditions"}
    assert frames.shape == clean[0].shape and not np.array_equal(frames, clean[0])


# ---------------------------------------------------------------------------------------------- the object
def _interior_values(frames, outlines, size, step: int = 4):
    """Per sampled frame, the grey values wholly inside the object (2 px off its rim)."""
    out = []
    for k in range(0, len(frames), step):
        sel = inside(outlines[k], size, erode=2)
        if sel.sum() >= 50:
            out.append(frames[k][..., 0][sel].astype(np.float64))
    return out


@pytest.mark.parametrize(("kind", "texture"), [("leaf", "stripes"), ("leaf", "blotches"), ("petal", "stripes"),
                                               ("petal", "blotches"), ("paper", "stripes"), ("paper", "blotches")])
@pytest.mark.slow
def test_stripes_and_blotches_are_as_dark_as_their_contrast(kind, texture):
    # The pattern's parts are 1 - c of the rest: once 5% of the pixels are in each, the 5-95% spread over the
    # median is at least c (the median is at most the light parts). A camera pixel blurs some of it away; plain,
    # the object spreads by the shading of its scan or gradient only.
    c = 0.6
    frames, outlines, params, _ = clip(size=MID, kind=kind, texture=texture, texture_contrast=c)
    spread = [(np.percentile(v, 95) - np.percentile(v, 5)) / np.median(v)
              for v in _interior_values(frames, outlines, MID)]
    plain = [(np.percentile(v, 95) - np.percentile(v, 5)) / np.median(v)
             for v in _interior_values(*plain_clip(kind)[:2], MID)]
    assert len(spread) >= 8
    assert np.median(spread) > 0.9 * c and np.median(spread) > 3 * np.median(plain)
    rec = params["conditions"]["object"]
    assert rec["texture"] == texture and rec["contrast"] == c
    assert rec["albedo_to_wall"][0] < rec["albedo_to_wall"][1] < rec["albedo_to_wall"][2]


@pytest.mark.parametrize("c", [0.3, 0.8])
def test_veins_put_the_darkest_pixels_at_their_contrast(c):
    # The gain on the scan's high-pass luminance puts its darkest 1% of texels at 1 - c of their local mean; on the
    # pixels, the darkest 1% over the object's median come within 0.1 of that (the local mean is not the median,
    # and the camera's blur lifts the thinnest veins).
    frames, outlines, params, _ = clip(size=MID, texture="veins", texture_contrast=c)
    ratio = [np.percentile(v, 1) / np.median(v) for v in _interior_values(frames, outlines, MID)]
    assert np.median(ratio) == pytest.approx(1 - c, abs=0.1)
    assert params["conditions"]["object"]["gain"] > 1  # the scan's own veins, strengthened


def test_a_pattern_is_exactly_its_contrast_in_the_texture():
    model = synth.petal_model()
    for texture in ("stripes", "blotches"):
        tex, rec = objects.dress_object(model.texture, model.outline, model.unit_from_tex, kind="petal",
                                        texture=texture, contrast=0.7, tone=None, wall_luma=60.0, px_per_unit=30.0,
                                        rng=np.random.default_rng(3))
        _, sel = objects.texel_grid(model.unit_from_tex, model.outline, tex.shape[:2])
        ratio = objects.luma(tex)[sel] / objects.luma(objects.camera_prefilter(model.texture, 128 / 2 / 30.0))[sel]
        assert ratio.min() == pytest.approx(0.3, abs=1e-4) and ratio.max() == pytest.approx(1.0, abs=1e-4)
        assert 0.1 < np.mean(ratio < 0.31) < 0.7  # a good part of the object is in the pattern, not all of it
        assert rec["albedo_to_wall"][1] == pytest.approx(objects.luma(tex)[sel].mean() / 60.0, abs=1e-4)


def _shade(params, size, fps=125.0):
    """The object's shading per frame (0.82-1 with its tilt), as the renderer computes it from the geometry."""
    p = synth.ClipParams.from_capture(params)
    cam = synth.Camera(synth.FOCAL_PX_480 * size[0] / 480, *size, np.radians(p.elevation_deg))
    fall = physics.simulate(inertia=p.inertia, t_end=synth.T_SETTLE[1] + 60.0, theta0=p.theta0_rad)
    offsets = synth.exposure_offsets(fps)
    times = (np.arange(p.frames)[:, None] / fps + offsets[None]).ravel()
    _, facing = synth.plate_homographies(fall, p, cam, times)
    return 0.82 + 0.18 * facing.reshape(p.frames, -1).mean(axis=1)


# the scans' rims are darker than their middles, by up to 3% of the mean (leaf_04); the card is even
@pytest.mark.parametrize(("kind", "tone", "wall", "rel"), [("leaf", 0.4, 180.0, 0.035), ("paper", 0.4, 110.0, 0.01),
                                                           ("leaf", 2.5, 30.0, 0.035), ("paper", 3.0, 40.0, 0.01)])
@pytest.mark.slow
def test_tone_sets_the_object_against_its_wall_on_a_grey_camera(kind, tone, wall, rel):
    frames, outlines, params, _ = clip(size=MID, kind=kind, tone=tone, wall_level=wall)
    assert np.array_equal(frames[..., 0], frames[..., 2])  # the grey camera: one plane of luminance
    shade = _shade(params, MID)
    bg = np.median(frames[::3, ..., 0].astype(np.float64), axis=0)
    ratios = []
    for k in range(0, len(frames), 3):
        sel = inside(outlines[k], MID, erode=2)
        ring = near(outlines[k], MID, 12) & ~near(outlines[k], MID, 4)
        ratios.append(np.mean(frames[k][..., 0][sel]) / np.mean(bg[ring]) / shade[k])
    # the ring's light is the object's within the vignette's slope over 12 px (under 1%)
    assert np.median(ratios) == pytest.approx(tone, rel=rel)
    assert np.median(bg) == pytest.approx(wall, rel=0.1)  # the wall's paint under a light of 0.9-1.04
    assert params["conditions"]["wall"]["level"] == wall
    assert params["conditions"]["object"]["albedo_to_wall"][1] == pytest.approx(tone, abs=1e-4)


def test_veins_are_the_leafs_own():
    with pytest.raises(InputError, match="^texture veins strengthens the leaf scans' own veins; a petal has none"):
        clip(kind="petal", texture="veins")


# ---------------------------------------------------------------------------------------------- the wall
def test_a_textured_wall_keeps_its_texture_from_frame_to_frame():
    frames, outlines, params, _ = clip(wall_texture=0.4)
    plain = clip()[0]
    away = ~np.any([near(o, SMALL, 4) for o in outlines], axis=0)
    hp = lambda a: a - cv2.GaussianBlur(a, (0, 0), 4)  # noqa: E731
    tex = hp(frames[0][..., 0].astype(np.float64))[away]
    noise = hp(plain[0][..., 0].astype(np.float64))[away]
    assert tex.std() > 2 * noise.std()  # grain and lines well above the sensor noise
    nxt = hp(frames[1][..., 0].astype(np.float64))[away]
    assert np.corrcoef(tex, nxt)[0, 1] > 0.8  # static: it is the wall's, not noise
    rec = params["conditions"]["wall"]
    assert rec["texture"] == 0.4 and rec["stains"] >= 1 and isinstance(rec["bricks"], bool)


# ---------------------------------------------------------------------------------------------- the cast shadow
def _expected_shadow(params, size, fps=125.0):
    """The shadow of each frame's mid-exposure outline by the recorded light, worked out here: the wall square to
    the camera's axis, ``gaps_m`` behind the object's centre; each point moves along the light's rays to it."""
    sh = params["conditions"]["shadow"]
    p = synth.ClipParams.from_capture(params)
    cam = synth.Camera(synth.FOCAL_PX_480 * size[0] / 480, *size, np.radians(p.elevation_deg))
    fall = physics.simulate(inertia=p.inertia, t_end=synth.T_SETTLE[1] + 60.0, theta0=p.theta0_rad)
    hs, _ = synth.plate_homographies(fall, p, cam, np.arange(p.frames) / fps)
    model = synth.leaf_model(int(p.shape[5:7]))
    plate = np.c_[model.outline, np.ones(len(model.outline))]
    pts = np.einsum("nij,kj->nki", np.linalg.inv(cam.intrinsics) @ hs, plate)  # camera frame, m
    a, b = np.radians(sh["light_angle_deg"]), np.radians(sh["light_azimuth_deg"])
    wall_z = np.array(sh["gaps_m"]) + pts[..., 2].mean(axis=1)
    t = wall_z[:, None] - pts[..., 2]
    on_wall = pts + t[..., None] * np.array([np.tan(a) * np.cos(b), np.tan(a) * np.sin(b), 1.0])
    img = on_wall @ cam.intrinsics.T
    return img[..., :2] / img[..., 2:3], t


@pytest.mark.slow
def test_a_detached_shadow_falls_where_the_geometry_puts_it():
    size = MID
    opts = {"light_angle": 35.0, "wall_distance": 0.15, "light_size": 1.0, "seed": 8}
    frames, outlines, params, _ = clip(size=size, **opts)
    plain = clip(size=size, seed=8)[0]
    sh = params["conditions"]["shadow"]
    assert 0.15 <= sh["darkness"] <= 0.6 and -180 <= sh["light_azimuth_deg"] <= 0
    shadows, t = _expected_shadow(params, size)
    assert min(sh["gaps_m"]) >= 0.15  # the object's centre; its nearest point comes 0.15 m from the wall
    # on the wall, the shadow is gap x tan(angle) off the object, as FOOTAGE.md has it
    assert np.linalg.norm(np.array(sh["offsets_px"]), axis=1).min() > 0
    checked = 0
    for k in range(len(frames)):
        pen = sh["penumbra_px"][k]
        zone = near(shadows[k], size, int(np.ceil(pen)) + 3)
        if (zone & near(outlines[k], size, 2)).any() or zone[[0, -1]].any() or zone[:, [0, -1]].any():
            continue  # touching the object or the frame: the visible shadow is not all of it
        a = polygon_moments(shadows[k])
        if a[0] < 50:  # nearly edge-on to the light: its area changes within the exposure, the blur's mean is off
            continue
        w = 1.0 - frames[k][..., 0].astype(np.float64) / plain[k][..., 0]  # darkness x coverage, plus quantisation
        w = np.where(zone, w, 0.0)
        y, x = np.mgrid[0:size[1], 0:size[0]] + 0.5
        measured = np.array([(w * x).sum(), (w * y).sum()]) / w.sum()
        assert measured == pytest.approx([a[1], a[2]], abs=0.1)
        assert w.sum() / a[0] == pytest.approx(sh["darkness"], rel=0.01)
        o = polygon_moments(outlines[k])
        # the record's own offsets, to what its gaps' 0.1 mm give (about 0.02 px here)
        assert sh["offsets_px"][k] == pytest.approx([a[1] - o[1], a[2] - o[2]], abs=0.05)
        checked += 1
    assert checked >= 10  # fully separate from the leaf in many frames
    assert np.mean(t) * np.tan(np.radians(35)) > 0.1  # a shadow more than 10 cm off the leaf on the wall


@pytest.mark.slow
def test_a_shadow_darkens_a_textured_wall_by_its_ratio_and_keeps_its_texture():
    size = MID
    opts = {"light_angle": 30.0, "wall_distance": 0.1, "light_size": 1.0, "wall_texture": 0.4, "color": True,
            "seed": 8}
    frames, outlines, params, _ = clip(size=size, **opts)
    plain = clip(size=size, seed=8, wall_texture=0.4, color=True)[0]
    sh = params["conditions"]["shadow"]
    shadows, _ = _expected_shadow(params, size)
    num, den, corr, twin = np.zeros(3), np.zeros(3), [], []
    for k in range(1, len(frames)):
        r = int(np.ceil(sh["penumbra_px"][k])) + 2
        full = cv2.erode(inside(shadows[k], size).astype(np.uint8), np.ones((2 * r + 1,) * 2, np.uint8)) > 0
        sel = full & ~near(outlines[k], size, 3)
        if sel.sum() < 100:
            continue
        a, b = frames[k][sel].astype(np.float64), plain[k][sel].astype(np.float64)
        num += a.sum(axis=0)
        den += b.sum(axis=0)
        corr.append(np.corrcoef(a.ravel(), b.ravel())[0, 1])
        twin.append(np.corrcoef(plain[k - 1][sel].astype(np.float64).ravel(), b.ravel())[0, 1])
    assert len(corr) >= 5
    ratio = num / den
    assert ratio == pytest.approx(np.full(3, 1 - sh["darkness"]), abs=0.01) and np.ptp(ratio) < 0.01
    # the wall's texture shows through: the shadowed wall matches the lit one as well as two lit frames do
    assert np.median(twin) > 0.8 and np.median(corr) > np.median(twin) - 0.05


# ---------------------------------------------------------------------------------------------- the hard preset
@pytest.mark.slow
def test_hard_footage_is_deterministic_valid_and_mixed(tmp_path):
    for run in ("a", "b"):
        synth.synthesize(tmp_path / run, clips=1, seed=3, size=SMALL, conditions="hard")
    for f in ("clip_000.mp4", "capture.json", "truth.json"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    capture = jsonio.read(tmp_path / "a" / "capture.json", "leafusd.capture")
    assert capture["conditions"]["preset"] == "hard" and set(capture["conditions"]["mix"]) == set(objects.MIXABLE)
    for c in capture["clips"]:
        assert {"object", "wall", "shadow", "flicker", "shake"} <= set(c["conditions"])
        assert "light_angle_deg" in c["conditions"]["shadow"]
    truth = json.loads((tmp_path / "a" / "truth.json").read_text())
    assert truth["sequences"] == synth.truth_features(clips=1, seed=3, size=SMALL)["sequences"]


def test_the_hard_mix_covers_its_cases_and_keeps_what_is_given():
    cond = synth.make_conditions("hard")
    drawn = [synth.clip_conditions(cond, "leaf", synth.condition_rng(1, i, synth.RNG_MIX)) for i in range(60)]
    assert {d.texture for d in drawn} == {"none", "veins", "stripes", "blotches"}
    assert {d.color for d in drawn} == {True, False}
    dark = [d for d in drawn if d.tone is not None and d.tone < 1]
    light = [d for d in drawn if d.tone is not None and d.tone > 1]
    assert dark and light and all(d.wall_level >= 90 for d in dark) and all(d.wall_level <= 45 for d in light)
    assert all(d.cast and not d.mix for d in drawn)
    fixed = synth.make_conditions("hard", texture="stripes", light_angle=20)
    again = [synth.clip_conditions(fixed, "leaf", synth.condition_rng(1, i, synth.RNG_MIX)) for i in range(10)]
    assert {d.texture for d in again} == {"stripes"} and {d.light_angle for d in again} == {20.0}
    # a condition given explicitly leaves the others' draws alone
    assert [d.tone for d in again] == [d.tone for d in drawn[:10]]
    assert {d.texture for d in (synth.clip_conditions(cond, "paper", synth.condition_rng(1, i, synth.RNG_MIX))
                                for i in range(30))} <= {"none", "stripes", "blotches"}


def test_default_conditions_record_nothing_new():
    assert synth.make_conditions().record() == {"preset": "clean", "color": False, "shadow": False, "flicker": 0.0,
                                                "shake": 0.0, "intruder": False}
    c = synth.make_conditions(light_angle=40)
    assert (c.shadow, c.light_angle, c.wall_distance, c.light_size) == (True, 40.0, objects.WALL_DISTANCE,
                                                                        objects.LIGHT_SIZE)


@pytest.mark.parametrize(("options", "message"), [
    ({"texture": "plaid"}, "^texture must be one of blotches, none, stripes, veins; got 'plaid'"),
    ({"texture": "stripes", "texture_contrast": 1.0}, r"^texture_contrast must be a number from 0 to 0\.9; got 1\.0"),
    ({"texture_contrast": 0.5}, "^texture_contrast sets the contrast of a texture; give texture="),
    ({"tone": 0}, r"^tone must be a number from 0\.05 to 5; got 0"),
    ({"tone": float("nan")}, r"^tone must be a number from 0\.05 to 5; got nan"),
    ({"wall_level": 300}, "^wall_level must be a number from 5 to 235 DN; got 300"),
    ({"wall_texture": -0.1}, r"^wall_texture must be a number from 0 to 0\.5; got -0\.1"),
    ({"light_angle": 80}, "^light_angle must be a number from 0 to 75 deg; got 80"),
    ({"wall_distance": -1}, "^wall_distance must be a number from 0 to 1 m; got -1"),
    ({"light_size": 45}, "^light_size must be a number from 0 to 30 deg; got 45"),
    ({"light_size": 5, "shadow": False}, "^light_size places a cast shadow; it cannot go with shadow=False"),
    ({"kind": "paper", "texture": "veins"}, "^texture veins strengthens the leaf scans' own veins; a paper"),
])
def test_bad_appearance_values_are_clear(options, message, tmp_path):
    looks = {k: v for k, v in options.items() if k != "kind"}
    with pytest.raises(InputError, match=message) as e:
        synth.synthesize(tmp_path / "x", clips=1, kind=options.get("kind", "leaf"),
                         conditions=synth.make_conditions(**looks))
    assert e.value.parameter == message[1:].split(" ")[0]  # the option the message leads with
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_cli_takes_the_appearance_flags(tmp_path):
    r = run_cli("synth", str(tmp_path / "f"), "--clips", "1", "--size", "160x140", "--conditions", "hard",
                "--texture", "stripes", "--tone", "0.4", "--wall-level", "150", "--light-angle", "25", "--quiet")
    assert r.returncode == 0, r.stderr
    capture = json.loads((tmp_path / "f" / "capture.json").read_text())
    cond = capture["conditions"]
    assert (cond["preset"], cond["texture"], cond["tone"], cond["wall_level"], cond["light_angle"]) == \
        ("hard", "stripes", 0.4, 150.0, 25.0)
    assert "texture" not in cond["mix"] and "light_angle" not in cond["mix"] and "wall_distance" in cond["mix"]
    obj = capture["clips"][0]["conditions"]["object"]
    assert obj["texture"] == "stripes" and obj["tone"] == 0.4
    r = run_cli("synth", str(tmp_path / "g"), "--tone", "9")
    assert r.returncode == 2 and "--tone must be a number from 0.05 to 5; got 9.0" in r.stderr
    r = run_cli("synth", str(tmp_path / "g"), "--texture-contrast", "0.5")
    assert r.returncode == 2 and "--texture-contrast sets the contrast of a texture" in r.stderr
