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
