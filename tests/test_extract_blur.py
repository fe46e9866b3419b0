"""The exposure estimated from the frames' smear (leafusd.extraction.blur) when none is given."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.special import ndtr

from leafusd import extract, synth
from leafusd.extraction import blur
from leafusd.files import jsonio, video

from .conftest import run_cli


def smeared_disc(length: float, *, angle: float = 0.0, radius: float = 22.0, contrast: float = 60.0,
                 size: int = 140) -> np.ndarray:
    """A disc's difference image smeared by a box of ``length`` px along ``angle`` (rad): the mean of many
    shifted anti-aliased copies."""
    out = np.zeros((size, size), np.float64)
    steps = np.linspace(-0.5, 0.5, 201) * length
    yy, xx = np.mgrid[:size, :size] + 0.5
    for t in steps:
        cx, cy = size / 2 + t * np.cos(angle), size / 2 + t * np.sin(angle)
        out += np.clip(radius + 0.5 - np.hypot(xx - cx, yy - cy), 0.0, 1.0)
    return (contrast * out / len(steps)).astype(np.float32)


@pytest.mark.parametrize("angle", [0.0, 0.6, 2.0])
def test_frame_smear_is_the_box_along_the_motion(angle):
    # a box of length L along the motion (e = 1/2.7 of a frame's motion): the widths along the motion against
    # across it give L, and the disc's own anti-aliased edge (a pixel) is its own width, whichever way it moves.
    # A smear longer than most of the disc's chords leaves lines that are all ramp, which read short
    rng = np.random.default_rng(1)
    for length in (3.0, 8.0, 16.0, 24.0):
        disc = smeared_disc(length, angle=angle)
        disc += (rng.normal(0.0, 0.5, disc.shape) * (disc > 0)).astype(np.float32)
        speed = 2.7 * length
        got, own = blur.frame_smear(disc, velocity=(speed * np.cos(angle), speed * np.sin(angle)), sigma=0.5)
        assert got == pytest.approx(length, abs=0.2 if length < 20 else 0.5), (length, got)
        assert 0.8 < own < 4.0, own


def test_clip_exposure_recovers_the_slope():
    rng = np.random.default_rng(3)
    speeds = rng.uniform(0.0, 30.0, 40)
    e = 0.45
    lengths = e * speeds + rng.normal(0.0, 0.3, 40)
    lengths[5] = 60.0  # an outlier frame (another object merged in) does not move the weighted median
    got, n = blur.clip_exposure(lengths, speeds)
    assert abs(got - e) < 0.03 and n == 40


def gaussian_edge_line(length: float, own: float, *, plateau: np.ndarray | None = None) -> np.ndarray:
    """One line along the motion: a 60-px object of level 50 (times ``plateau``, its own shading) whose Gaussian
    edges of width ``own`` (2·IQR) are smeared by a box of ``length`` px, sampled at pixel centres."""
    x = np.arange(-40.0, 140.0)
    sigma = own / (2.0 * blur.NORMAL_IQR)
    starts = np.linspace(0.0, length, 401)
    edge = np.mean([ndtr((x - a) / sigma) - ndtr((x - a - 60.0) / sigma) for a in starts], axis=0)
    return 50.0 * edge * (1.0 if plateau is None else plateau)


@pytest.mark.parametrize("length", [0.0, 2.0, 5.0, 12.0])
def test_line_width_is_the_smeared_gaussian_edge(length):
    # the width's law that frame_smear fits: a box on a Gaussian edge (sampled at pixel centres and read
    # between them linearly: 0.2 px at most), and not widened by the object's own pixel-to-pixel texture along
    # its plateau (10%: under 1 px, where an equivalent width, the rise over its squared slope, counted it as rise)
    texture = 1.0 + 0.1 * np.random.default_rng(5).standard_normal(180)
    expected = float(blur.smeared_width(length, 3.0))
    for plateau in (None, texture):
        widths, _, _, _ = blur.line_widths(gaussian_edge_line(length, 3.0, plateau=plateau)[None, :], sigma=0.0)
        assert widths[0] == pytest.approx(expected, abs=0.2 if plateau is None else 1.0), (plateau is None, widths)


def test_narrower_side_only_beyond_the_noise():
    # the two sides' widths from one distribution: alike, but for about 3 sets in 1000 (3 standard errors)
    weights = np.ones(40)
    alike = 0
    for seed in range(400):
        rng = np.random.default_rng(seed)
        rise, fall = 3.0 + 0.4 * rng.standard_normal((2, 40))
        alike += blur.narrower_side(rise, fall, weights) is None
    assert alike >= 392
    # one side widened by a margin shaded on that side (1 px, 9 standard errors of the medians' difference) is
    # the object's own: the other side is the narrower; with one line, or no weight, neither is
    rng = np.random.default_rng(7)
    rise, fall = 3.0 + 0.4 * rng.standard_normal((2, 40))
    assert blur.narrower_side(rise, fall + 1.0, weights) == "rise"
    assert blur.narrower_side(rise + 1.0, fall, weights) == "fall"
    assert blur.narrower_side(rise[:1], fall[:1] + 5.0, weights[:1]) is None
    assert blur.narrower_side(rise, fall + 1.0, np.zeros(40)) is None


def test_line_widths_take_the_side_a_shaded_margin_leaves_alone():
    # lines whose fall runs through a margin 2-4 px wide at half the object's level: their width is their
    # rise's, the smeared edge's own, not the mean of the two, which the margin widens
    lines = np.stack([gaussian_edge_line(5.0, 2.0, plateau=np.where(np.arange(180) >= 96 + (i % 3), 0.5, 1.0))
                      for i in range(12)])
    widths, _, sec, _ = blur.line_widths(lines, sigma=0.5)
    assert np.median(widths) == pytest.approx(float(blur.smeared_width(5.0, 2.0)), abs=0.3)
    assert np.allclose(sec, 1.0, atol=0.2)


def test_still_object_gives_no_blur():
    disc = smeared_disc(0.0)
    assert np.isnan(blur.frame_smear(disc, velocity=(0.0, 0.0), sigma=0.5)).all()
    assert blur.clip_exposure(np.full(10, np.nan), np.zeros(10)) == (0.0, 0)
    # slow frames whose smear stays within the smears' noise: not measurable, 0
    rng = np.random.default_rng(4)
    speeds = rng.uniform(0.0, 0.5, 30)
    assert blur.clip_exposure(rng.normal(0.0, 0.3, 30), speeds) == (0.0, 0)
    assert blur.clip_exposure(np.array([0.5, 1.0]), np.array([1.0, 2.0])) == (0.0, 0)
    # smears that fit e = 0.3 exactly but stay shorter than the edges' own width (2 px): not measurable; the
    # same smears on 1-px edges are
    speeds = np.linspace(3.0, 6.0, 30)
    assert blur.clip_exposure(0.3 * speeds, speeds, np.full(30, 2.0)) == (0.0, 0)
    assert blur.clip_exposure(0.3 * speeds, speeds, np.full(30, 1.0)) == (0.3, 30)


def test_object_difference_keeps_the_faint_ramp_and_drops_the_rest():
    d = np.zeros((40, 60), np.float32)
    d[10:30, 10:30] = 50.0
    d[10:30, 30:38] = 4.0  # a faint smeared tail, under the region's threshold, joined to it
    d[5:8, 50:55] = 40.0  # something else
    inside = np.zeros((40, 60), np.uint8)
    inside[10:30, 10:30] = 1
    out = blur.object_difference(d, inside, sigma=1.0)
    assert out[20, 35] == 4.0 and out[6, 52] == 0.0 and out.dtype == np.float32


@pytest.fixture(scope="module")
def fast_footage(tmp_path_factory):
    """One 60-fps leaf clip at each of two exposures, moved away from its capture.json."""
    root = tmp_path_factory.mktemp("blur")
    out = {}
    for e in (0.3, 0.9):
        folder = root / f"e{e}"
        truth = synth.synthesize(folder, clips=1, seed=2024, fps=60.0, conditions=synth.make_conditions(exposure=e),
                                 codec="ffv1")
        (folder / "capture.json").unlink()
        out[e] = (folder, truth)
    return out


@pytest.mark.slow
def test_estimate_on_clips_of_known_exposure(fast_footage):
    # the estimate reads 0.33 at 0.3 and 0.77 at 0.9 here, and 0.22-0.25 at 0.2, 0.43 at 0.45 (medians over
    # 8 clips) on other seeds (bench/extract_blur.py); synth's S exposure samples span the whole shutter time, so
    # its smear reads as a box S/(S - 1) times the nominal one (0.25 at 0.2, 0.34 at 0.3, 0.94 at 0.9). Long
    # smears read short (a leaf's chords shorter than the smear). 0.15 is the worst miss here and a quarter more
    for e, (folder, _truth) in fast_footage.items():
        doc = extract.extract([folder], fps=60.0)
        (clip,) = doc["clips"]
        assert clip["exposure"]["estimated"] is True and clip["exposure"]["frames"] >= 10
        assert abs(clip["exposure"]["value"] - e) < 0.15, (e, clip["exposure"])


@pytest.mark.slow
def test_given_exposure_overrides_the_estimate(fast_footage):
    folder, _ = fast_footage[0.9]
    path = next(folder.glob("clip_*"))
    clip = video.read_clip(path)
    given = extract.extract_clip(clip, exposure=0.5)
    assert given.exposure == {"value": 0.5, "estimated": False}
    estimated = extract.extract_clip(clip)
    assert estimated.exposure["estimated"] and estimated.exposure["value"] != 0.5
    assert given.sequences[0]["l1"] != estimated.sequences[0]["l1"]


@pytest.mark.slow
def test_report_in_the_document_and_json(fast_footage, tmp_path):
    folder, _ = fast_footage[0.3]
    out = tmp_path / "f.json"
    r = run_cli("extract", str(folder), "-o", str(out), "--fps", "60", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)["summary"]
    (rep,) = summary["exposure"]
    assert rep["estimated"] is True and 0.0 < rep["value"] <= 1.0
    doc = jsonio.read(out, "leafusd.features")  # checked against the schema
    assert doc["clips"][0]["exposure"] == {k: v for k, v in rep.items() if k != "source"}
    r = run_cli("extract", str(folder), "-o", str(out), "--fps", "60", "--exposure", "0.25", "--json", "--quiet")
    (rep_given,) = json.loads(r.stdout)["summary"]["exposure"]
    assert rep_given == {"source": rep["source"], "value": 0.25, "estimated": False}
    # and the printed report says it on the clip's line
    r = run_cli("extract", str(folder), "-o", str(out), "--fps", "60", "--force")
    assert r.returncode == 0, r.stderr
    (line,) = [x for x in r.stdout.splitlines() if x.startswith(rep["source"] + ":")]
    assert line.endswith(f"; exposure {rep['value']:g} estimated from {rep['frames']} frames"), line
