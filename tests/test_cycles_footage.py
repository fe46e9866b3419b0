"""The committed Cycles clips (tests/data/cycles): footage from a renderer we did not write, with exact truth.

They are rendered once by tests/interop/make_cycles_footage.py (Blender in its own venv, some minutes), so these
tests do not render: they check that the committed files are what the current scripts would make (the recorded
hash), that they decode as stated, and that truth.json is the projection of the recorded poses.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from leafusd import synth
from leafusd.features import FEATURES
from leafusd.files import jsonio, video

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "cycles"
REGENERATE = "python tests/interop/make_cycles_footage.py (README in tests/data/cycles)"


@pytest.fixture(scope="module")
def maker():
    spec = importlib.util.spec_from_file_location("make_cycles_footage",
                                                  ROOT / "tests" / "interop" / "make_cycles_footage.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def capture():
    return jsonio.read(DATA / "capture.json", "leafusd.capture")


@pytest.fixture(scope="module")
def truth():
    return jsonio.read(DATA / "truth.json", "leafusd.features")


def test_the_committed_clips_come_from_the_current_scripts(maker):
    recorded = (DATA / "source.sha256").read_text().split()[0]
    assert recorded == maker.source_hash(), f"the Cycles scripts changed since the clips were rendered: {REGENERATE}"


def test_a_changed_script_or_sprite_changes_the_hash(maker, tmp_path):
    for rel in maker.sources():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes((ROOT / rel).read_bytes())
    assert maker.source_hash(tmp_path) == maker.source_hash()
    assert {"tests/interop/cycles_footage.py", "tests/interop/cycles_scene.py",
            "tests/interop/make_cycles_footage.py"} <= set(maker.sources())
    for rel in maker.sources():
        before = (tmp_path / rel).read_bytes()
        (tmp_path / rel).write_bytes(before + b"\n")
        assert maker.source_hash(tmp_path) != maker.source_hash(), rel
        (tmp_path / rel).write_bytes(before)


def test_the_clips_decode_to_the_stated_frames(capture, maker):
    assert capture["frame_size"] == [maker.WIDTH, maker.HEIGHT] and capture["fps"] == maker.FPS
    assert len(capture["clips"]) == len(maker.CLIPS)
    for rec in capture["clips"]:
        clip = video.read_clip(DATA / f"{rec['name']}.mp4")
        assert clip.frames.shape == (rec["frames"], maker.HEIGHT, maker.WIDTH, 3)
        assert clip.fps == pytest.approx(maker.FPS, abs=1e-3)
        # a picture, not a blank: the wall fills the frame and the sensor noise is there
        assert 60 < clip.frames.mean() < 220 and clip.frames[0].std() > 1.0


def test_truth_is_the_projection_of_the_recorded_poses(capture, truth, maker):
    assert [s["source"] for s in truth["sequences"]] == [f"{c['name']}.mp4" for c in capture["clips"]]
    for rec, seq in zip(capture["clips"], truth["sequences"], strict=True):
        again = maker.truth_sequence(rec)
        assert again["frames"] == seq["frames"] == list(range(rec["frames"]))
        for k in (*FEATURES, "elongation"):
            np.testing.assert_allclose(again[k], seq[k], atol=1e-4, err_msg=k)
    assert truth["pixel_size"] == pytest.approx(capture["pixel_size"])
    assert truth["pixel_size"] == pytest.approx(synth.KINDS["leaf"].distance_m / synth.FOCAL_PX_480)


def test_the_leaf_stays_in_the_picture_and_never_turns_edge_on(capture, maker):
    for rec in capture["clips"]:
        polys = maker.recorded_outlines(rec)
        lo, hi = polys.reshape(-1, 2).min(axis=0), polys.reshape(-1, 2).max(axis=0)
        assert (lo >= synth.MARGIN_PX).all() and (hi <= np.array([maker.WIDTH, maker.HEIGHT]) - synth.MARGIN_PX).all()
        p = rec["cycles"]["poses"]
        normal = maker.rotations(np.array(p["quaternion_wxyz"]))[:, :, 2]
        sight = np.array(p["centre_m"]) / np.linalg.norm(p["centre_m"], axis=1, keepdims=True)
        facing = np.abs(np.sum(normal * sight, axis=1))
        assert facing.min() >= synth.MIN_FACING
        assert facing.min() < 0.5  # it does tumble: some frames show less than half its face


def test_blenders_own_silhouettes_agree_with_the_projected_truth(capture, maker):
    """The check the maker ran on Blender's leaf-only pass (box-filtered, SIL_SCALE x, 16 samples a pixel)
    against the truth outline's exact coverage on that grid: the projection and the camera are Blender's to
    within a quarter of the pass's own pixel, and the coverage differs by what 16 samples leave on the edge."""
    px = 1.0 / maker.SIL_SCALE
    for rec in capture["clips"]:
        check = rec["cycles"]["silhouette_check"]
        assert len(check["frames"]) >= 5 and check["scale"] == maker.SIL_SCALE
        assert max(check["cx"], check["cy"], check["l1"], check["l2"]) < px / 4, check
        assert check["area_ratio"] < 0.01 and check["mismatch"] < 0.02, check


def test_the_committed_data_stays_small():
    total = sum(p.stat().st_size for p in DATA.iterdir() if p.is_file())
    assert total < 2_000_000, f"{total} bytes under {DATA}"
