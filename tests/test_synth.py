"""The footage synthesizer: the published model, camera-like frames, exact truth, determinism."""

import json
import time

import cv2
import numpy as np
import pytest
from scipy.optimize import minimize

from leafusd import physics, synth
from leafusd.errors import InputError
from leafusd.features import polygon_features
from leafusd.files import jsonio, video

from .conftest import run_cli


def test_apw_model_flutters_at_low_inertia():
    fall = physics.simulate(inertia=0.6, t_end=120.0)
    pose = fall.at(np.linspace(60, 120, 3000))
    assert np.degrees(np.abs(pose["theta"]).max()) < 90  # swings, never turns over
    swings = np.sum(np.diff(np.sign(np.diff(pose["x"]))) != 0)
    assert swings >= 4  # it glides from side to side
    assert pose["y"][-1] < pose["y"][0]  # and falls


def test_apw_model_tumbles_at_high_inertia():
    fall = physics.simulate(inertia=1.4, t_end=120.0)
    theta = fall.at(np.linspace(60, 120, 3000))["theta"]
    assert abs(theta[-1] - theta[0]) > 4 * np.pi  # keeps rotating one way
    assert np.all(np.diff(theta) * np.sign(theta[-1] - theta[0]) > -1e-3)


@pytest.mark.slow
def test_truth_documents_validate_and_describe_the_clips(footage):
    truth = jsonio.read(footage / "truth.json", "leafusd.features")
    capture = jsonio.read(footage / "capture.json", "leafusd.capture")
    assert truth["fps"] == 125.0 and len(truth["sequences"]) == 3
    for seq, clip in zip(truth["sequences"], capture["clips"], strict=True):
        n = len(seq["frames"])
        assert 50 <= n <= 90 and clip["frames"] == n
        assert seq["frames"] == list(range(n))
        assert all(len(seq[k]) == n for k in ("cx", "cy", "theta", "l1", "l2", "dx", "dy"))
        assert seq["frame_size"] == [480, 420]
        assert np.all(np.abs(np.diff(seq["theta"])) < 90)
        assert np.mean(seq["dy"]) > 0  # falling: image y grows
        decoded = video.read_clip(footage / seq["source"])
        assert decoded.frames.shape == (n, 420, 480, 3) and decoded.fps == 125.0
    assert truth["pixel_size"] == pytest.approx(capture["pixel_size"])


@pytest.mark.slow
def test_silhouette_rotates_and_foreshortens(footage):
    truth = json.loads((footage / "truth.json").read_text())
    for seq in truth["sequences"]:
        assert np.ptp(seq["theta"]) > 10  # turns in the image
        ratio = np.array(seq["l2"]) / np.array(seq["l1"])
        assert np.ptp(ratio) > 0.05  # changes shape as the plate tilts


@pytest.mark.slow
def test_same_seed_same_bytes_and_clips_do_not_depend_on_count(footage, tmp_path):
    synth.synthesize(tmp_path, clips=1, seed=1234)
    assert (tmp_path / "clip_000.mp4").read_bytes() == (footage / "clip_000.mp4").read_bytes()
    t1 = json.loads((tmp_path / "truth.json").read_text())["sequences"][0]
    t0 = json.loads((footage / "truth.json").read_text())["sequences"][0]
    assert t1 == t0


@pytest.mark.slow
def test_parallel_synthesis_gives_the_same_bytes(footage, tmp_path):
    synth.synthesize(tmp_path, clips=2, seed=1234, jobs=2)
    for i in range(2):
        assert (tmp_path / f"clip_{i:03d}.mp4").read_bytes() == (footage / f"clip_{i:03d}.mp4").read_bytes()


@pytest.mark.slow
def test_other_seed_other_footage(tmp_path, footage):
    synth.synthesize(tmp_path, clips=1, seed=99)
    assert (tmp_path / "clip_000.mp4").read_bytes() != (footage / "clip_000.mp4").read_bytes()


@pytest.mark.slow
def test_frames_look_like_a_camera(footage):
    truth = json.loads((footage / "truth.json").read_text())
    seq = truth["sequences"][0]
    frames = video.read_clip(footage / seq["source"]).frames.astype(np.float64)
    # sensor noise: consecutive frames differ on the static wall; H.264 keeps most of the model's 1-2 DN
    bg_diff = (frames[1] - frames[0])[:40, :40]
    assert 0.6 < bg_diff.std() / np.sqrt(2) < 3.0
    # uneven light: the median background is darker in the corners than in the middle (vignette)
    med = np.median(frames[::5], axis=0).mean(axis=2)
    assert med[200:220, 230:250].mean() - med[:20, :20].mean() > 1.5
    # anti-aliased edges: partial values between object and wall around the outline
    k = len(seq["frames"]) // 2
    cx, cy = int(seq["cx"][k]), int(seq["cy"][k])
    crop = np.abs(frames[k] - med[..., None]).mean(axis=2)[cy - 60:cy + 60, cx - 60:cx + 60]
    obj = np.percentile(crop, 99)
    partial = np.sum((crop > 0.2 * obj) & (crop < 0.8 * obj))
    assert partial > 0.5 * (seq["l1"][k] + seq["l2"][k])


@pytest.mark.slow
def test_lossless_footage_keeps_the_full_sensor_noise(tmp_path):
    synth.synthesize(tmp_path, clips=1, seed=8, codec="ffv1")
    frames = video.read_clip(tmp_path / "clip_000.avi").frames.astype(np.float64)
    noise = (frames[1] - frames[0])[:40, :40].std() / np.sqrt(2)
    assert 1.0 < noise < 1.8  # sqrt(0.8 + 0.012 * I) DN for a wall of I = 50..100


def test_motion_blur_widens_edges_along_the_motion():
    model = synth.paper_model()
    poly = model.outline * 20 + [50, 50]
    still = synth.coverage(poly[None], 0, 0, 100, 100)
    moving = synth.coverage(np.stack([poly + [dx, 0] for dx in np.linspace(-2, 2, 5)]), 0, 0, 100, 100)
    assert still.sum() == pytest.approx(moving.sum(), rel=1e-3)
    partial = lambda a: np.sum((a > 0.05) & (a < 0.95))  # noqa: E731
    assert partial(moving) > 1.5 * partial(still)


@pytest.mark.slow
def test_truth_is_the_outline_of_the_rendered_object(footage):
    # The rendered coverage of the exact outline gives back the truth: nothing is estimated from pixels.
    truth = json.loads((footage / "truth.json").read_text())["sequences"][0]
    capture = json.loads((footage / "capture.json").read_text())["clips"][0]
    p = synth.ClipParams.from_capture(capture)
    cam = synth.Camera(synth.FOCAL_PX_480, 480, 420, np.radians(p.elevation_deg))
    fall = physics.simulate(inertia=p.inertia, t_end=synth.T_SETTLE[1] + 60.0, theta0=p.theta0_rad)
    model = synth.leaf_model(int(p.shape[5:7]))
    hs, _ = synth.plate_homographies(fall, p, cam, np.arange(p.frames) / 125.0)
    outlines = synth.project(hs, model.outline)
    for k in (0, p.frames // 2, p.frames - 1):
        f = polygon_features(outlines[k])
        assert f["cx"] == pytest.approx(truth["cx"][k], abs=1e-3)
        assert f["l1"] == pytest.approx(truth["l1"][k], abs=1e-3)


@pytest.mark.parametrize("kind", ["petal", "paper"])
@pytest.mark.slow
def test_other_kinds(kind, tmp_path):
    truth = synth.synthesize(tmp_path, clips=1, seed=5, kind=kind)
    seq = truth["sequences"][0]
    assert 50 <= len(seq["frames"]) <= 90 and np.mean(seq["dy"]) > 0


@pytest.mark.slow
def test_default_h264_clips_are_small_and_complete(footage):
    for f in sorted(footage.glob("clip_*.mp4")):
        clip = video.read_clip(f)
        assert len(clip.frames) == clip.declared_frames > 0
        assert f.stat().st_size < 3_000_000


def test_bad_options_are_clear():
    with pytest.raises(InputError, match="^kind must be one of leaf, paper, petal"):
        synth.synthesize("/tmp/unused", kind="rock")
    with pytest.raises(InputError, match="^clips must be at least 1"):
        synth.synthesize("/tmp/unused", clips=0)
    with pytest.raises(InputError, match=r"^size must be at least 64x64 px; got 63x420"):
        synth.synthesize("/tmp/unused", size=(63, 420))


def test_the_cli_refuses_a_bad_size_by_its_option(tmp_path):
    r = run_cli("synth", "-o", str(tmp_path / "s"), "--clips", "1", "--size", "63x420")
    assert r.returncode == 2 and "error: --size must be at least 64x64 px; got 63x420" in r.stderr
    r = run_cli("synth", "-o", str(tmp_path / "s"), "--clips", "1", "--size", "161x140")
    assert r.returncode == 2 and "--size 161x140: H.264 (4:2:0) needs an even width and height" in r.stderr
    assert "ffv1 codec" in r.stderr and not (tmp_path / "s").exists()


# ---------------------------------------------------------------------------------------------- camera conditions
SMALL = (160, 140)


def small_clip(seed: int = 5, i: int = 0, size: tuple[int, int] = SMALL, **conditions):
    """A clip at 160x140, rendered in memory: (frames, outlines, capture params, truth sequence)."""
    return synth.clip_frames(i, seed=seed, size=size, conditions=synth.make_conditions(**conditions))


def outline_mask(outline, grow: int, size: tuple[int, int] = SMALL) -> np.ndarray:
    """Pixels touched by an outline, grown by ``grow`` px."""
    m = (synth.polygon_coverage(outline, *size) > 0).astype(np.uint8)
    return cv2.dilate(m, np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)) > 0 if grow else m > 0


@pytest.fixture(scope="module")
def clean_clip():
    return small_clip()


@pytest.mark.parametrize("conditions", [
    {"color": True}, {"shadow": True}, {"flicker": 0.1}, {"shake": 2.0}, {"exposure": 1.0}, {"intruder": True},
    {"preset": "real", "intruder": True},
])
@pytest.mark.slow
def test_conditions_leave_motion_and_truth_alone(conditions, clean_clip):
    frames, outlines, params, seq = small_clip(**conditions)
    assert np.array_equal(outlines, clean_clip[1])
    assert seq == clean_clip[3]
    assert {k: v for k, v in params.items() if k != "conditions"} == \
        {k: v for k, v in clean_clip[2].items() if k != "conditions"}
    assert seq == synth.truth_features(clips=1, seed=5, size=SMALL)["sequences"][0]
    assert frames.shape == clean_clip[0].shape and not np.array_equal(frames, clean_clip[0])


def test_default_footage_is_grey_and_records_its_conditions(tmp_path):
    synth.synthesize(tmp_path, clips=1, seed=5, size=SMALL, codec="ffv1")
    frames = video.read_clip(tmp_path / "clip_000.avi").frames
    assert np.array_equal(frames[..., 0], frames[..., 1]) and np.array_equal(frames[..., 1], frames[..., 2])
    assert np.array_equal(frames, small_clip()[0])  # the file holds exactly the rendered frames
    capture = jsonio.read(tmp_path / "capture.json", "leafusd.capture")
    assert capture["exposure"] == 0.2
    assert capture["conditions"] == {"preset": "clean", "color": False, "shadow": False, "flicker": 0.0,
                                     "shake": 0.0, "intruder": False}
    assert capture["clips"][0]["conditions"] == {}


def test_color_paints_each_wall_its_own_hue():
    hues = []
    for i in range(2):
        frames, _, params, _ = small_clip(i=i, color=True)
        wall = np.median(frames[::6].reshape(-1, SMALL[0] * SMALL[1], 3), axis=0).mean(axis=0)  # RGB of the wall
        assert np.ptp(wall) > 4  # not grey
        painted = np.array(params["conditions"]["color"]["wall_rgb"])
        assert wall / wall.sum() == pytest.approx(painted / painted.sum(), abs=0.01)
        hues.append(params["conditions"]["color"]["hue_deg"])
    assert abs(hues[0] - hues[1]) > 10


@pytest.mark.slow
def test_shadow_darkens_the_wall_by_its_darkness_in_every_channel():
    size = (320, 280)  # a leaf large enough to have pixels wholly in its shadow, clear of the leaf
    plain, outlines, _, _ = small_clip(seed=11, size=size, color=True)
    shaded, _, params, _ = small_clip(seed=11, size=size, color=True, shadow=True)
    sh = params["conditions"]["shadow"]
    assert 0.15 <= sh["darkness"] <= 0.5 and 0 <= sh["softness_px"] <= 4 and np.hypot(*sh["offset_px"]) <= 30
    num, den = np.zeros(3), np.zeros(3)
    for k in range(len(outlines)):
        # fully in the shadow (eroded by the penumbra and the blur), away from the leaf itself
        inside = (synth.polygon_coverage(outlines[k] + sh["offset_px"], *size) > 0.999).astype(np.uint8)
        r = int(np.ceil(3 * sh["softness_px"])) + 2
        inside = cv2.erode(inside, np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0
        sel = inside & ~outline_mask(outlines[k], 3, size)
        num += shaded[k][sel].sum(axis=0)
        den += plain[k][sel].sum(axis=0)
    assert den.min() > 1000 * 50  # a thousand pixels or more
    ratio = num / den
    assert ratio == pytest.approx(np.full(3, 1 - sh["darkness"]), abs=0.01)
    assert np.ptp(ratio) < 0.01  # the wall keeps its hue


def test_flicker_follows_the_recorded_gains():
    frames, outlines, params, _ = small_clip(flicker=0.1)
    fl = params["conditions"]["flicker"]
    assert fl["mains_hz"] in (100.0, 120.0) and len(fl["gains"]) == len(frames)
    gains = np.array(fl["gains"])
    assert 0.05 < np.ptp(gains) < 0.3
    away = ~np.any([outline_mask(o, 6) for o in outlines], axis=0)  # never near the leaf
    assert away.sum() > 1000
    wall = frames[:, away, 0].astype(np.float64).mean(axis=1)
    assert np.corrcoef(wall, gains)[0, 1] > 0.99
    assert wall / gains == pytest.approx(np.full(len(gains), np.median(wall / gains)), rel=0.003)


def test_mains_flicker_aliases_and_is_weakened_by_the_exposure():
    a = synth.flicker_gains(0.1, 60, 125.0, 0.2, np.random.default_rng(1))
    rng = np.random.default_rng(1)
    mains, phase, drift = (100.0, 120.0)[int(rng.integers(2))], rng.uniform(0, 2 * np.pi), rng.uniform(-0.05, 0.05)
    t = np.arange(60) / 125.0
    amp = 0.1 * abs(np.sinc(mains * 0.2 / 125.0))
    ramp = -np.cos(np.pi * np.arange(60) / 59)
    assert a["gains"] == pytest.approx(1 + amp * np.sin(2 * np.pi * mains * t + phase) + drift * ramp, abs=1e-5)
    long = synth.flicker_gains(0.1, 60, 125.0, 1.0, np.random.default_rng(1))
    assert np.ptp(np.array(long["gains"]) - drift * ramp) < np.ptp(np.array(a["gains"]) - drift * ramp)


def _fourier_shift(a: np.ndarray, b: np.ndarray, window: np.ndarray) -> np.ndarray:
    """(dx, dy) with b(x) = a(x - d): the peak of the windowed cross-correlation, found on its Fourier series."""
    fa, fb = np.fft.fft2(a * window), np.fft.fft2(b * window)
    r = fb * np.conj(fa)
    c = np.real(np.fft.ifft2(r))
    iy, ix = np.unravel_index(np.argmax(c), c.shape)
    h, w = c.shape
    d0 = np.array([(ix + w // 2) % w - w // 2, (iy + h // 2) % h - h // 2], float)
    kx, ky = 2 * np.pi * np.fft.fftfreq(w)[None, :], 2 * np.pi * np.fft.fftfreq(h)[:, None]
    return minimize(lambda d: -np.real(np.sum(r * np.exp(1j * (kx * d[0] + ky * d[1])))), d0,
                    method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-9}).x


@pytest.mark.slow
def test_shake_moves_the_whole_picture_by_the_recorded_shifts():
    frames, outlines, params, _ = small_clip(shake=2.0, color=True)  # three noise planes to average
    shifts = np.array(params["conditions"]["shake"]["shifts_px"])
    assert shifts.shape == (len(frames), 2)
    assert np.median(shifts, axis=0) == pytest.approx([0, 0], abs=1e-4)  # the truth's camera is the median one
    assert np.abs(shifts).max() <= synth.MARGIN_PX - 1 and shifts.std(axis=0).min() > 0.3
    g = frames.astype(np.float64).mean(axis=3)
    g -= np.stack([cv2.GaussianBlur(x, (0, 0), 6) for x in g])  # the marks, without the light's gradient
    hann = cv2.createHanningWindow(SMALL, cv2.CV_64F)
    errors, coarse = [], []
    for k in range(5, len(frames), 7):
        wall = ~(outline_mask(outlines[0], 7) | outline_mask(outlines[k], 7))
        window = cv2.GaussianBlur(wall.astype(np.float64), (0, 0), 3) * hann
        want = shifts[k] - shifts[0]
        coarse.append(np.array(cv2.phaseCorrelate(g[0], g[k], window)[0]) - want)
        errors.append(_fourier_shift(g[0], g[k], window) - want)
    assert np.abs(coarse).max() < 0.25  # OpenCV's phase correlation: its peak fit is coarse
    assert np.abs(errors).max() < 0.1


def test_longer_exposure_widens_the_edges(clean_clip):
    def partial(frames):
        bg = np.median(frames[::4].astype(np.float64), axis=0)
        d = np.abs(frames.astype(np.float64) - bg).mean(axis=3)
        top = np.percentile(d, 99.9, axis=(1, 2))[:, None, None]
        return np.sum((d > 0.15 * top) & (d < 0.85 * top))
    long = small_clip(exposure=1.0)[0]
    assert partial(long) > 1.25 * partial(clean_clip[0])
    assert [synth.Conditions(exposure=e).samples for e in (0.2, 0.5, 1.0)] == [5, 13, 25]


@pytest.mark.slow
def test_intruder_releases_and_leaves_without_covering_the_leaf(clean_clip):
    frames, outlines, params, _ = small_clip(intruder=True, color=True)
    hand = params["conditions"]["intruder"]
    assert hand["kind"] == "hand" and 3 <= len(hand["frames"]) <= 16 and hand["frames"][0] <= 2
    assert max(hand["frames"]) < 16  # it has left the picture
    plain = small_clip(color=True)[0]
    changed = np.abs(frames.astype(int) - plain).max(axis=3) > 0
    for k in range(len(frames)):
        assert changed[k].any() == (k in hand["frames"])
        covered = changed[k] & outline_mask(outlines[k], 0) & ~cv2.dilate(
            outline_mask(outlines[k], 0).astype(np.uint8) ^ cv2.erode(outline_mask(outlines[k], 0).astype(np.uint8),
                                                                      np.ones((5, 5), np.uint8)), None).astype(bool)
        assert covered.sum() == 0  # never more than the leaf's rim


@pytest.mark.slow
def test_conditions_are_deterministic(tmp_path):
    for run in ("a", "b"):
        synth.synthesize(tmp_path / run, clips=1, seed=5, size=SMALL,
                         conditions=synth.make_conditions("real", intruder=True))
    for f in ("clip_000.mp4", "capture.json", "truth.json"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    capture = jsonio.read(tmp_path / "a" / "capture.json", "leafusd.capture")
    assert capture["exposure"] == 0.5
    assert capture["conditions"] == {"preset": "real", "color": True, "shadow": True, "flicker": 0.06,
                                     "shake": 1.0, "intruder": True}
    assert set(capture["clips"][0]["conditions"]) == {"color", "shadow", "flicker", "shake", "intruder"}


def test_presets_are_overridden_by_explicit_values():
    c = synth.make_conditions("real", shake=0, color=False)
    assert (c.color, c.shadow, c.flicker, c.shake, c.exposure, c.intruder) == (False, True, 0.06, 0.0, 0.5, False)
    assert synth.make_conditions() == synth.Conditions()


@pytest.mark.parametrize(("options", "message"), [
    ({"shake": -1}, "^shake must be from 0 to 3 px; got -1"),
    ({"flicker": 0.6}, "^flicker must be a fraction from 0 to 0.5"),
    ({"exposure": 0}, r"^exposure must be in \(0, 1\]"),
    ({"exposure": 1.5}, r"^exposure must be in \(0, 1\]"),
])
def test_bad_condition_values_are_clear(options, message, tmp_path):
    with pytest.raises(InputError, match=message) as e:
        synth.synthesize(tmp_path / "x", clips=1, conditions=synth.make_conditions(**options))
    assert e.value.parameter == next(iter(options))
    with pytest.raises(InputError, match=message):  # conditions made without make_conditions are checked too
        synth.synthesize(tmp_path / "x", clips=1, conditions=synth.Conditions(**options))
    assert not (tmp_path / "x").exists()


def test_an_unknown_preset_is_refused(tmp_path):
    with pytest.raises(InputError, match="^conditions must be one of clean, hard, real") as e:
        synth.synthesize(tmp_path / "x", clips=1, conditions="dusk")
    assert e.value.parameter == "conditions" and not (tmp_path / "x").exists()


@pytest.mark.slow
def test_cli_takes_the_condition_flags(tmp_path):
    r = run_cli("synth", str(tmp_path / "f"), "--clips", "1", "--size", "160x140", "--conditions", "real",
                "--no-color", "--shake", "0", "--flicker", "0.1", "--exposure", "0.3", "--intruder", "--quiet")
    assert r.returncode == 0, r.stderr
    capture = json.loads((tmp_path / "f" / "capture.json").read_text())
    assert capture["exposure"] == 0.3
    assert capture["conditions"] == {"preset": "real", "color": False, "shadow": True, "flicker": 0.1,
                                     "shake": 0.0, "intruder": True}
    r = run_cli("synth", str(tmp_path / "g"), "--shake", "-0.5")
    assert r.returncode == 2 and "--shake must be from 0 to 3 px" in r.stderr
    r = run_cli("synth", str(tmp_path / "g"), "--exposure", "2")
    assert r.returncode == 2 and "--exposure must be in (0, 1]" in r.stderr


@pytest.mark.parametrize("fps", ["inf", "nan", "3", "1", "0", "-5"])
def test_a_frame_rate_no_clip_can_have_is_refused_up_front(tmp_path, fps):
    """Issue 16: `--fps inf` ran for 24 s; below 3.75 fps the shortest clip has under the two frames its truth needs
    (`--fps 1` was an internal error)."""
    t = time.monotonic()
    r = run_cli("synth", "-o", str(tmp_path / "f"), "--clips", "2", "--fps", fps)
    assert r.returncode == 2 and "error: --fps must be a number of at least 3.75" in r.stderr, r.stderr
    assert time.monotonic() - t < 10 and not (tmp_path / "f").exists()


@pytest.mark.slow
def test_a_frame_rate_too_high_for_a_fall_says_so():
    """Above 125 fps a clip keeps its frames and lasts less: at 1e300 fps nothing moves, and the message is about
    the frame rate, not the frame size."""
    with pytest.raises(InputError, match=r"^fps: cannot draw a leaf clip at 1e\+300 fps: its 50-90 frames last at most "
                                         r".* use a lower fps=N \(about 125 or less\)$") as e:
        synth.truth_features(clips=1, fps=1e300)
    assert e.value.parameter == "fps"
