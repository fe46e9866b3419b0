"""The tracker: where a track seeds, the pieces of one object, and a second mover still told apart."""

import numpy as np

from leafusd import extract

from .test_extract import ellipse, falling, make_frames, write


def _hidden_with_a_blob(k):
    # the object hidden in frames 25-29, while a small still blob shows elsewhere in just those frames: every
    # frame has exactly one region, and the middle of the clip is the blob's
    return [ellipse(50, 150, 8, 5, 0)] if 25 <= k < 30 else falling(k, x0=150.0)


def test_the_track_seeds_where_the_region_moves_with_its_neighbours(tmp_path):
    n = 60
    doc = extract.extract([write(tmp_path / "blob.avi", make_frames(n, _hidden_with_a_blob))])
    (entry,) = doc["clips"]
    tracked = [f for s in doc["sequences"] for f in s["frames"]]
    # the object's frames are tracked, the blob's are not: they are a gap, not part of the track
    assert not set(range(25, 30)) & set(tracked)
    assert len(tracked) >= n - 5 - 2
    for s in doc["sequences"]:
        want = np.array([falling(k, x0=150.0)[0].mean(axis=0) for k in s["frames"]])
        got = np.c_[s["cx"], s["cy"]]
        assert np.abs(got - want).max() <= 1.0
    assert {g["reason"] for g in entry["gaps"]} <= {"lost", "missing", "ambiguous"}
    assert sum(g["end"] - g["start"] + 1 for g in entry["gaps"]) == n - len(tracked)


def _in_two(k, *, band=6.0):
    """A frame of ``falling``'s leaf with a band ``band`` px wide across its middle of the wall's own colour: the
    object matches the wall there, and comes as two regions."""
    from leafusd.synth import polygon_coverage

    from .test_extract import H, W
    rng = np.random.default_rng(k)
    wall = np.array([70.0, 85.0, 100.0])
    poly = falling(k)[0]
    centre = poly.mean(axis=0)
    t = np.radians(20 + 2 * k)
    along, across = np.array([np.cos(t), -np.sin(t)]), np.array([np.sin(t), np.cos(t)])
    rect = np.array([centre + sa * band / 2 * along + sb * 12.0 * across for sa, sb in
                     ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    img = np.ones((H, W, 3)) * wall
    a = polygon_coverage(poly, W, H)[..., None]
    img = img * (1 - a) + np.array([210.0, 180.0, 40.0]) * a
    b = polygon_coverage(rect, W, H)[..., None]
    img = img * (1 - b) + wall * b
    return np.clip(img + rng.normal(0, 1.5, img.shape) + 0.5, 0, 255).astype(np.uint8)


def test_an_object_in_two_pieces_is_one_region(tmp_path):
    n = 50
    doc = extract.extract([write(tmp_path / "two.avi", np.stack([_in_two(k) for k in range(n)]))])
    assert not doc["rejected"], doc["rejected"]
    (entry,) = doc["clips"]
    assert entry["report"]["tracked"] == n
    (seq,) = doc["sequences"]
    want = np.array([falling(k)[0].mean(axis=0) for k in seq["frames"]])
    # the band is across the middle: the centroid of the two pieces joined is the leaf's
    assert np.abs(np.c_[seq["cx"], seq["cy"]] - want).max() <= 0.5
    assert abs(np.median(seq["l1"]) - 36.0) <= 1.5 and abs(np.median(seq["l2"]) - 16.0) <= 1.5


def _turning(k):
    """``falling``'s path, the leaf turning edge-on (its width through zero) in frames 0, 25 and 50."""
    b = 8.0 * abs(np.sin((k - 25) / 8.0)) + 0.1
    return [ellipse(120 + 15 * np.sin(k / 6), 30 + 2.5 * k, 18, b, 20 + 2 * k, n=96)]


def test_an_object_that_vanishes_edge_on_is_a_gap_not_the_end(tmp_path):
    from leafusd.synth import polygon_coverage, polygon_features

    from .test_extract import H, W
    rng, wall, n = np.random.default_rng(0), np.array([70.0, 85.0, 100.0]), 60
    frames = []
    for k in range(n):  # a faint leaf (14 DN above the wall): edge-on, its sliver is below the noise's threshold
        a = polygon_coverage(_turning(k)[0], W, H)[..., None]
        img = np.ones((H, W, 3)) * wall * (1 - a) + (wall + 14.0) * a + rng.normal(0, 1.5, (H, W, 3))
        frames.append(np.clip(img + 0.5, 0, 255).astype(np.uint8))
    doc = extract.extract([write(tmp_path / "turn.avi", np.stack(frames))])
    (entry,) = doc["clips"]
    gaps = [(g["start"], g["end"], g["reason"]) for g in entry["gaps"]]
    # the frames edge-on are gaps in the middle; the track goes on after each
    assert [g for g in gaps if g[0] > 0] == [(25, 25, "missing"), (50, 50, "missing")]
    assert entry["report"]["tracked"] == n - 3 and len(doc["sequences"]) == 3
    for s in doc["sequences"]:
        want = np.array([[f["cx"], f["cy"]] for f in (polygon_features(_turning(k)[0]) for k in s["frames"])])
        assert np.median(np.abs(np.c_[s["cx"], s["cy"]] - want)) <= 0.3
