"""The footage synthesizer: the published model, camera-like frames, exact truth, determinism."""

import json

import numpy as np
import pytest

from leafusd import physics, synth
from leafusd.exchange import jsonio, video
from leafusd.features import polygon_features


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


def test_silhouette_rotates_and_foreshortens(footage):
    truth = json.loads((footage / "truth.json").read_text())
    for seq in truth["sequences"]:
        assert np.ptp(seq["theta"]) > 10  # turns in the image
        ratio = np.array(seq["l2"]) / np.array(seq["l1"])
        assert np.ptp(ratio) > 0.05  # changes shape as the plate tilts


def test_same_seed_same_bytes_and_clips_do_not_depend_on_count(footage, tmp_path):
    synth.synthesize(tmp_path, clips=1, seed=1234)
    assert (tmp_path / "clip_000.mp4").read_bytes() == (footage / "clip_000.mp4").read_bytes()
    t1 = json.loads((tmp_path / "truth.json").read_text())["sequences"][0]
    t0 = json.loads((footage / "truth.json").read_text())["sequences"][0]
    assert t1 == t0


def test_parallel_synthesis_gives_the_same_bytes(footage, tmp_path):
    synth.synthesize(tmp_path, clips=2, seed=1234, jobs=2)
    for i in range(2):
        assert (tmp_path / f"clip_{i:03d}.mp4").read_bytes() == (footage / f"clip_{i:03d}.mp4").read_bytes()


def test_other_seed_other_footage(tmp_path, footage):
    synth.synthesize(tmp_path, clips=1, seed=99)
    assert (tmp_path / "clip_000.mp4").read_bytes() != (footage / "clip_000.mp4").read_bytes()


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


def test_truth_is_the_outline_of_the_rendered_object(footage):
    # The rendered coverage of the exact outline gives back the truth: nothing is estimated from pixels.
    truth = json.loads((footage / "truth.json").read_text())["sequences"][0]
    capture = json.loads((footage / "capture.json").read_text())["clips"][0]
    p = synth.ClipParams(**{**capture, "offset_m": tuple(capture["offset_m"])})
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
def test_other_kinds(kind, tmp_path):
    truth = synth.synthesize(tmp_path, clips=1, seed=5, kind=kind)
    seq = truth["sequences"][0]
    assert 50 <= len(seq["frames"]) <= 90 and np.mean(seq["dy"]) > 0


def test_default_h264_clips_are_small_and_complete(footage):
    for f in sorted(footage.glob("clip_*.mp4")):
        clip = video.read_clip(f)
        assert len(clip.frames) == clip.declared_frames > 0
        assert f.stat().st_size < 3_000_000


def test_bad_options_are_clear():
    with pytest.raises(Exception, match="--kind must be one of leaf, paper, petal"):
        synth.synthesize("/tmp/unused", kind="rock")
    with pytest.raises(Exception, match="--clips must be at least 1"):
        synth.synthesize("/tmp/unused", clips=0)
    with pytest.raises(Exception, match="--size must look like 480x420"):
        synth.parse_size("big")
