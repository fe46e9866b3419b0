"""The per-clip report of extraction: frames in view, tracked and dropped by reason, each reason made by a clip
drawn to cause it; the CLI's line, --json, the schema, and the overlay's drawing of why a frame was dropped."""

import json

import cv2
import numpy as np
import pytest

from leafusd import extract
from leafusd.errors import InputError
from leafusd.extraction import clip as clipmod
from leafusd.extraction import overlay
from leafusd.extraction.command import report_line
from leafusd.extraction.segment import Segmenter
from leafusd.files import jsonio, schema, video
from leafusd.synth import polygon_coverage, polygon_features

from .conftest import run_cli
from .test_extract import H, W, ellipse, falling, make_frames, write


def _check_counts(doc: dict, entry: dict) -> dict:
    """The report of a clip's entry, after checking that its counts add up and agree with its gaps and
    sequences."""
    rep = entry["report"]
    assert rep["frames"] == entry.get("frames", rep["frames"])
    assert rep["tracked"] + sum(rep["dropped"].values()) == rep["frames"]
    assert rep["in_view"] == rep["frames"] - rep["dropped"]["border"] - rep["dropped"]["outside"]
    assert set(rep["dropped"]) == set(extract.GAP_REASONS)
    if "gaps" in entry:
        for reason, n in rep["dropped"].items():
            assert n == sum(g["end"] - g["start"] + 1 for g in entry["gaps"] if g["reason"] == reason), reason
        ids = set(entry["sequences"])
        assert rep["tracked"] == sum(len(s["frames"]) for s in doc["sequences"] if s["id"] in ids)
    return rep


def _only(rep: dict, **want: int) -> None:
    """The report drops exactly ``want`` frames by reason, and none for any other reason."""
    assert rep["dropped"] == {r: want.get(r.replace("-", "_"), 0) for r in extract.GAP_REASONS}


# ------------------------------------------------------------------------------------------- clips, by reason
def _leaving(k):
    return falling(k, speed=3.0)  # reaches the bottom edge around frame 51 and is gone around frame 61


def _entering(k):
    return [ellipse(120, -40 + 3 * k, 18, 8, 20 + 2 * k)]  # comes in from above the picture


def _frames_touching(shapes, n):
    """Frames (first, last) where the outline crosses the picture's edge: partly in view, by geometry."""
    touch = [k for k in range(n) if any(p[:, 1].max() > H - 1.5 and p[:, 1].min() < H or
                                        p[:, 1].min() < 1.5 and p[:, 1].max() > 0 for p in shapes(k))]
    return touch[0], touch[-1]


@pytest.mark.parametrize("shapes, first_out", [(_leaving, False), (_entering, True)], ids=["leaving", "entering"])
@pytest.mark.slow
def test_an_object_out_of_the_picture_is_out_of_view(tmp_path, shapes, first_out):
    n = 80 if shapes is _leaving else 70
    doc = extract.extract([write(tmp_path / "view.avi", make_frames(n, shapes))])
    (entry,) = doc["clips"]
    rep = _check_counts(doc, entry)
    a, b = _frames_touching(shapes, n)
    # the border frames are those where the outline crosses the edge (its soft rim and the 3x3 grouping reach a
    # pixel or two further: a frame either side); "outside" the ones before it comes in or after it has left
    assert abs(rep["dropped"]["border"] - (b - a + 1)) <= 2
    outside = a if first_out else n - 1 - b
    assert abs(rep["dropped"]["outside"] - outside) <= 1
    assert rep["dropped"]["missing"] == 0 and rep["in_view"] == n - rep["dropped"]["border"] - rep["dropped"]["outside"]
    reasons = [g["reason"] for g in entry["gaps"]]
    assert reasons == (["outside", "border"] if first_out else ["border", "outside"])
    assert rep["tracked"] == n - rep["dropped"]["border"] - rep["dropped"]["outside"]


@pytest.mark.slow
def test_an_object_hidden_mid_clip_is_missing(tmp_path):
    doc = extract.extract([write(tmp_path / "gap.avi", make_frames(60, lambda k: [] if 25 <= k < 30 else falling(k)))])
    rep = _check_counts(doc, doc["clips"][0])
    _only(rep, missing=5)
    assert rep["in_view"] == 60 and rep["tracked"] == 55


@pytest.mark.slow
def test_two_objects_side_by_side_are_ambiguous(tmp_path):
    def shapes(k):  # for six frames the object is two alike, one either side of where it was going
        y = 30 + 2.5 * k
        if 20 <= k < 26:
            return [ellipse(120 - 14, y, 18, 7, 90), ellipse(120 + 14, y, 18, 7, 90)]
        return [ellipse(120, y, 18, 7, 90)]

    doc = extract.extract([write(tmp_path / "side.avi", make_frames(50, shapes))])
    (entry,) = doc["clips"]
    _only(_check_counts(doc, entry), ambiguous=6)
    assert entry["gaps"] == [{"start": 20, "end": 25, "reason": "ambiguous"}]


@pytest.mark.slow
def test_two_objects_merging_are_merged(tmp_path):
    def shapes(k):
        s = falling(k)
        if 30 <= k < 36:  # something joins the object for a few frames
            c = s[0].mean(axis=0)
            s.append(ellipse(c[0] + 22, c[1], 16, 10, 0))
        return s

    doc = extract.extract([write(tmp_path / "merge.avi", make_frames(60, shapes))])
    _only(_check_counts(doc, doc["clips"][0]), merged=6)
    assert {"start": 30, "end": 35, "reason": "merged"} in doc["clips"][0]["gaps"]


@pytest.mark.slow
def test_a_region_that_does_not_continue_the_track_is_lost(tmp_path):
    def shapes(k):  # the object hides while something small moves in the far corner, out of the track's reach
        s = [] if 25 <= k < 30 else falling(k, x0=185.0)
        return s + ([ellipse(30, 170, 12, 6, 0)] if 24 <= k < 31 else [])

    doc = extract.extract([write(tmp_path / "lost.avi", make_frames(60, shapes))])
    _only(_check_counts(doc, doc["clips"][0]), lost=5)


@pytest.mark.slow
def test_a_single_tracked_frame_between_gaps_is_short(tmp_path):
    frames = make_frames(50, lambda k: [] if (20 <= k < 25 or 26 <= k < 31) else falling(k))
    doc = extract.extract([write(tmp_path / "short.avi", frames)])
    (entry,) = doc["clips"]
    _only(_check_counts(doc, entry), missing=10, short=1)
    assert {"start": 25, "end": 25, "reason": "short"} in entry["gaps"]
    assert all(25 not in s["frames"] for s in doc["sequences"])


@pytest.mark.slow
def test_a_region_that_is_all_shadow_is_shadow_only(tmp_path, monkeypatch):
    # When all of a tracked region is its own cast shadow, the coverage left is zero (Segmenter.coverage takes
    # the shadow out). Which footage does that depends on the shadow test's thresholds (a uniform darkening of
    # the wall alone is taken out in segmentation, test_a_shadow_in_view_without_its_object_is_shadow_only; a tint
    # beyond the chroma test is measured); so the
    # coverage is made zero here for frames 20-24, and the frames must be reported shadow-only, not lost.
    real = Segmenter.coverage

    def all_shadow(self, frame, background, region, **kw):
        a, origin = real(self, frame, background, region, **kw)
        k = round((region.centre[1] - 30) / 2.5)  # the frame, from falling's path
        return (np.zeros_like(a) if 20 <= k < 25 else a), origin

    monkeypatch.setattr(Segmenter, "coverage", all_shadow)
    doc = extract.extract([write(tmp_path / "shade.avi", make_frames(50, falling))])
    (entry,) = doc["clips"]
    _only(_check_counts(doc, entry), shadow_only=5)
    assert entry["gaps"] == [{"start": 20, "end": 24, "reason": "shadow-only"}]


def test_mark_helpers_label_frames_in_place():
    status = np.array(["missing", "missing", "ok", "missing", "lost", "ok", "missing"], dtype=object)
    clipmod._mark_outside(status)
    assert list(status) == ["outside", "outside", "ok", "missing", "lost", "ok", "outside"]
    still = np.array(["missing"] * 4, dtype=object)
    clipmod._mark_outside(still)  # nothing ever moves: no first or last sighting, all missing
    assert list(still) == ["missing"] * 4
    reasons = clipmod.frame_reasons(np.array(["ok", "missing", "ok", "ok", "merged", "ok"], dtype=object))
    assert list(reasons) == ["short", "missing", "ok", "ok", "merged", "short"]


def test_clip_report_refuses_a_reason_it_does_not_define():
    with pytest.raises(ValueError, match=r"frame reasons \['blurred'\] are not defined in GAP_REASONS"):
        clipmod.clip_report(np.array(["ok", "blurred"], dtype=object))


# ------------------------------------------------------------------------------------------- rejected clips
@pytest.mark.slow
def test_rejected_clips_carry_their_report(tmp_path):
    still = write(tmp_path / "still.avi", make_frames(40, lambda k: []))
    two = write(tmp_path / "two.avi", make_frames(50, lambda k: falling(k, x0=60.0) + falling(k, x0=180.0)))
    doc = extract.extract([still, two])
    assert doc["clips"] == [] and [r["source"] for r in doc["rejected"]] == [str(still), str(two)]
    _only(_check_counts(doc, doc["rejected"][0]), missing=40)
    _only(_check_counts(doc, doc["rejected"][1]), ambiguous=50)
    assert doc["rejected"][1]["report"]["in_view"] == 50 and doc["rejected"][1]["report"]["tracked"] == 0
    schema.validate({**doc, "fps": 125.0}, "leafusd.features")  # the schema takes a rejected clip's report


def test_a_clip_refused_before_segmenting_has_no_report(tmp_path):
    doc = extract.extract([write(tmp_path / "one.avi", make_frames(1, falling))])
    assert doc["rejected"][0]["reason"].startswith("only 1 frame") and "report" not in doc["rejected"][0]


# ------------------------------------------------------------------------------------------- the CLI
def test_report_line_lists_the_frames_in_view_dropped_by_reason():
    rep = {"frames": 82, "in_view": 78, "tracked": 74,
           "dropped": {**{r: 0 for r in extract.GAP_REASONS}, "border": 1, "outside": 3, "ambiguous": 3, "merged": 1}}
    assert report_line("clip_003.mp4", rep) == \
        "clip_003.mp4: 78 of 82 frames in view, 74 tracked; dropped: 3 ambiguous, 1 merged"
    clean = {"frames": 5, "in_view": 5, "tracked": 5, "dropped": dict.fromkeys(extract.GAP_REASONS, 0)}
    assert report_line("a.mp4", clean) == "a.mp4: 5 of 5 frames in view, 5 tracked"
    # an exposure estimated from the frames is said, with how many frames it came from; a given one is not
    assert report_line("a.mp4", clean, {"value": 0.34, "estimated": True, "frames": 43}) == \
        "a.mp4: 5 of 5 frames in view, 5 tracked; exposure 0.34 estimated from 43 frames"
    assert report_line("a.mp4", clean, {"value": 0.0, "estimated": True, "frames": 0}) == \
        "a.mp4: 5 of 5 frames in view, 5 tracked; exposure 0 estimated (no measurable motion blur)"
    assert report_line("a.mp4", clean, {"value": 0.5, "estimated": False}) == report_line("a.mp4", clean)


@pytest.mark.slow
def test_cli_prints_a_line_per_clip_and_json_carries_the_reports(tmp_path):
    gap = write(tmp_path / "gap.avi", make_frames(60, lambda k: [] if 25 <= k < 30 else falling(k)))
    still = write(tmp_path / "still.avi", make_frames(40, lambda k: []))
    out = tmp_path / "f.json"
    r = run_cli("extract", str(gap), str(still), "-o", str(out))
    assert r.returncode == 2, r.stderr
    lines = r.stdout.splitlines()
    # the clip has no capture.json and no blur to measure: its estimate is 0, and the line says so
    assert ("gap.avi: 60 of 60 frames in view, 55 tracked; dropped: 5 missing; exposure 0 estimated (no measurable "
            "motion blur)") in lines
    assert f"{still}: 40 of 40 frames in view, 0 tracked; dropped: 40 missing" in lines
    assert f"{still}: no moving object found in 40 of 40 frames; no sequence left" in r.stderr
    doc = jsonio.read(out, "leafusd.features")  # the report validates against the schema on read
    assert doc["clips"][0]["report"]["dropped"]["missing"] == 5
    quiet = run_cli("extract", str(gap), "-o", str(tmp_path / "q.json"), "--quiet")
    assert quiet.returncode == 0 and quiet.stdout == ""
    js = run_cli("extract", str(gap), str(still), "-o", str(tmp_path / "j.json"), "--json")
    summary = json.loads(js.stdout)["summary"]  # nothing but the JSON on stdout
    assert summary["reports"] == [{"source": "gap.avi", "report": doc["clips"][0]["report"]},
                                  {"source": str(still), "report": doc["rejected"][0]["report"]}]


# ------------------------------------------------------------------------------------------- the schema
def _doc_with(report: dict, gaps: list | None = None) -> dict:
    return {"format": "leafusd.features", "version": 1, "fps": 125.0, "sequences": [],
            "clips": [{"source": "a.mp4", "frames": 10, "sequences": [], "gaps": gaps or [], "report": report}]}


def test_schema_accepts_the_report_and_older_files_without_it():
    rep = {"frames": 10, "in_view": 8, "tracked": 5,
           "dropped": {**dict.fromkeys(extract.GAP_REASONS, 0), "outside": 2, "shadow-only": 3}}
    gaps = [{"start": 0, "end": 1, "reason": "outside"}, {"start": 5, "end": 7, "reason": "shadow-only"}]
    schema.validate(_doc_with(rep, gaps), "leafusd.features")
    old = _doc_with(rep, [{"start": 0, "end": 1, "reason": "several"}])
    del old["clips"][0]["report"]
    schema.validate(old, "leafusd.features")
    with pytest.raises(InputError, match="'bogus' is not one of"):
        schema.validate(_doc_with(rep, [{"start": 0, "end": 1, "reason": "bogus"}]), "leafusd.features")
    missing_reason = {**rep, "dropped": {k: v for k, v in rep["dropped"].items() if k != "short"}}
    with pytest.raises(InputError, match="clips/0/report/dropped: 'short' is a required property"):
        schema.validate(_doc_with(missing_reason), "leafusd.features")
    with pytest.raises(InputError, match="report/dropped: Additional properties are not allowed"):
        schema.validate(_doc_with({**rep, "dropped": {**rep["dropped"], "blurred": 1}}), "leafusd.features")
    with pytest.raises(InputError, match="report/in_view: -1 is less than the minimum of 0"):
        schema.validate(_doc_with({**rep, "in_view": -1}), "leafusd.features")


def test_schema_lists_every_reason_the_table_defines():
    defs = schema.load_schema("features.schema.json")["$defs"]
    assert set(defs["reason"]["enum"]) == set(extract.GAP_REASONS) | {"several"}
    assert set(defs["report"]["properties"]["dropped"]["required"]) == set(extract.GAP_REASONS)


# ------------------------------------------------------------------------------------------- the overlay
def _shadowed_leaf(k, rng):
    """A green leaf with its soft cast shadow beside it (offset 9, 6 px), hidden in frames 25-29."""
    img = np.ones((H, W, 3)) * [95.0, 80.0, 70.0]
    if not 25 <= k < 30:
        poly = falling(k)[0]
        shade = cv2.GaussianBlur(polygon_coverage(poly + [9.0, 6.0], W, H), (0, 0), 1.5)
        img *= 1.0 - 0.4 * shade[..., None]
        a = polygon_coverage(poly, W, H)[..., None]
        img = img * (1 - a) + np.array([60.0, 150.0, 40.0]) * a
    return np.clip(img + rng.normal(0, 1.2, img.shape) + 0.5, 0, 255).astype(np.uint8)


def _filled(poly: np.ndarray) -> np.ndarray:
    out = np.zeros((H, W), np.uint8)
    cv2.fillPoly(out, [np.round(poly).astype(np.int32)], 1)
    return out > 0


def test_overlay_draws_the_shadow_the_pieces_and_each_dropped_frames_reason():
    rng = np.random.default_rng(7)
    frames = np.stack([_shadowed_leaf(k, rng) for k in range(40)])
    res = extract.extract_clip(video.Clip("s.avi", frames, 125.0, None), overlay=True)
    assert res.gaps == [{"start": 25, "end": 29, "reason": "missing"}]
    ov = res.overlay.astype(int)
    k = 10
    poly = falling(k)[0]
    # what was taken for the shadow, beside the leaf, is tinted blue; nothing far from it is
    only_shadow = _filled(poly + [9.0, 6.0]) & ~cv2.dilate(_filled(poly).astype(np.uint8), np.ones((5, 5))).astype(bool)
    blue = (ov[k, ..., 2] - ov[k, ..., 0] > 60) & (ov[k, ..., 2] - ov[k, ..., 1] > 40)
    assert blue[only_shadow].mean() > 0.5 and not blue[:, :60].any()
    # a region of one piece is what the green outline shows: its own contour is not drawn beside it
    assert not np.all(np.abs(ov[k] - overlay.PIECES[0]) < 60, axis=2).any()
    # a dropped frame (nothing moves in it: nothing else to draw) is dimmed, with its reason written on it
    want = cv2.addWeighted(frames[27], 0.6, np.zeros_like(frames[27]), 0.4, 0.0)
    cv2.putText(want, "frame 27: left out (missing)", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1,
                cv2.LINE_AA)
    np.testing.assert_array_equal(res.overlay[27], want)


def test_overlay_writes_the_refined_reasons(tmp_path):
    frames = make_frames(80, lambda k: falling(k, speed=3.0))
    res = extract.extract_clip(video.Clip("exit.avi", frames, 125.0, None), overlay=True)
    assert [g["reason"] for g in res.gaps] == ["border", "outside"]
    last = res.gaps[-1]["end"]
    want = cv2.addWeighted(frames[last], 0.6, np.zeros_like(frames[last]), 0.4, 0.0)
    cv2.putText(want, f"frame {last}: left out (outside)", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                (255, 255, 255), 1, cv2.LINE_AA)
    np.testing.assert_array_equal(res.overlay[last], want)
    # where the region was not measured (it touches the border), its own contour is drawn in the first piece's
    # colour, on its edge, which the 3x3 grouping of segmentation puts a pixel or so outside the leaf's
    k = res.gaps[0]["start"] + 2
    poly = falling(k, speed=3.0)[0]
    piece = np.all(np.abs(res.overlay[k].astype(int) - overlay.PIECES[0]) < 60, axis=2)
    ys, xs = np.nonzero(piece)
    assert len(xs) > 20
    d = [cv2.pointPolygonTest(poly.astype(np.float32).reshape(-1, 1, 2), (x + 0.5, y + 0.5), True)
         for x, y in zip(xs, ys, strict=True)]
    assert np.median(np.abs(d)) <= 2.5


def test_region_pieces_hook_takes_the_pieces_when_a_region_has_them():
    region = extract.Region(np.array([[[1, 1]], [[8, 1]], [[8, 8]], [[1, 8]]], np.int32), 64.0, np.zeros(2),
                            np.zeros(3), False)
    assert [p.tolist() for p in overlay.region_pieces(region)] == [region.contour.tolist()]
    a = np.array([[[2, 2]], [[8, 2]], [[8, 8]], [[2, 8]]], np.int32)
    b = np.array([[[22, 2]], [[28, 2]], [[28, 8]], [[22, 8]]], np.int32)
    region.pieces = [a, b]  # as grouping an object's pieces will give them
    assert overlay.region_pieces(region) == [a, b]
    img = np.zeros((12, 32, 3), np.uint8)
    overlay.draw_pieces(img, overlay.region_pieces(region), (0, 0))
    for (x0, x1), colour in (((0, 12), overlay.PIECES[0]), ((20, 32), overlay.PIECES[1])):
        drawn = img[:, x0:x1].reshape(-1, 3)
        brightest = drawn[drawn.sum(axis=1).argmax()].astype(int)
        nearest = min(overlay.PIECES, key=lambda c: np.abs(brightest - c).sum())
        assert nearest == colour


# ------------------------------------------------------------------------------------------- shadow in view
def _leaving_with_its_shadow(k, rng):
    """A green leaf falling out of the picture, its soft cast shadow 45 px above it: in view for longer."""
    img = np.ones((H, W, 3)) * [95.0, 80.0, 70.0]
    poly = _leaving(k)[0]
    shade = cv2.GaussianBlur(polygon_coverage(poly + [0.0, -45.0], W, H), (0, 0), 1.5)
    img *= 1.0 - 0.4 * shade[..., None]
    a = polygon_coverage(poly, W, H)[..., None]
    img = img * (1 - a) + np.array([60.0, 150.0, 40.0]) * a
    return np.clip(img + rng.normal(0, 1.2, img.shape) + 0.5, 0, 255).astype(np.uint8)


@pytest.mark.slow
def test_a_shadow_in_view_without_its_object_is_shadow_only(tmp_path):
    n, rng = 85, np.random.default_rng(5)
    doc = extract.extract([write(tmp_path / "shade.avi", np.stack([_leaving_with_its_shadow(k, rng)
                                                                    for k in range(n)]))])
    (entry,) = doc["clips"]
    rep = _check_counts(doc, entry)
    # by geometry: the leaf is gone (its rim too) while its shadow still shows (a pixel of soft rim either way)
    gone = [k for k in range(n) if _leaving(k)[0][:, 1].min() > H + 1.0]
    shown = [k for k in gone if (_leaving(k)[0][:, 1] - 45.0).min() < H - 2.0]
    assert len(shown) >= 8
    assert abs(rep["dropped"]["shadow-only"] - len(shown)) <= 2
    assert rep["dropped"]["missing"] == 0 and rep["dropped"]["lost"] == 0
    reasons = [g["reason"] for g in entry["gaps"]]
    # the last of the shadow, cut by the edge, may pass for a region at the border: out of view either way
    assert reasons[:2] == ["border", "shadow-only"] and reasons[-1] == "outside"
    assert set(reasons[2:]) <= {"border", "outside"}
    (seq,) = doc["sequences"]
    want = np.array([[f["cx"], f["cy"]] for f in (polygon_features(_leaving(k)[0]) for k in seq["frames"])])
    assert np.abs(np.c_[seq["cx"], seq["cy"]] - want).max() <= 0.5
