"""The feature definitions, on outlines and masks whose answers are known."""

import numpy as np
import pytest

from leafusd import features as F
from leafusd.synth import coverage


def rect(cx, cy, length, width, deg):
    """Rectangle centred at (cx, cy) in y-down px, long axis at ``deg`` counter-clockwise on screen."""
    t = np.radians(deg)
    along = np.array([np.cos(t), -np.sin(t)])
    across = np.array([np.sin(t), np.cos(t)])
    corners = [(+1, +1), (-1, +1), (-1, -1), (+1, -1)]
    return np.array([[cx, cy] + a * length / 2 * along + b * width / 2 * across for a, b in corners])


def test_rectangle_moments_match_closed_form():
    area, cx, cy, mu20, mu11, mu02 = F.polygon_moments(rect(10.0, 20.0, 8.0, 2.0, 0.0))
    assert area == pytest.approx(16.0)
    assert (cx, cy) == pytest.approx((10.0, 20.0))
    assert mu20 == pytest.approx(8.0**3 * 2.0 / 12)
    assert mu02 == pytest.approx(2.0**3 * 8.0 / 12)
    assert mu11 == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("deg", [-80.0, -30.0, 0.0, 25.0, 60.0, 89.0])
def test_theta_is_counter_clockwise_on_screen(deg):
    f = F.polygon_features(rect(50.0, 50.0, 30.0, 10.0, deg))
    assert f["theta"] == pytest.approx(deg, abs=1e-9)
    assert (f["l1"], f["l2"]) == pytest.approx((30.0, 10.0))


def test_theta_points_up_right_for_a_shape_rising_to_the_right():
    # In image rows (y down), a segment from (0, 10) to (10, 0) rises to the right on screen: +45 degrees.
    poly = np.array([[0.0, 10.0], [10.0, 0.0], [10.5, 0.5], [0.5, 10.5]])
    assert F.polygon_features(poly)["theta"] == pytest.approx(45.0, abs=1e-6)


def test_orientation_of_the_polygon_does_not_matter():
    p = rect(5, 7, 9, 3, 33)
    a, b = F.polygon_features(p), F.polygon_features(p[::-1])
    assert a == pytest.approx(b)


def test_unwrap_removes_jumps_through_90():
    got = F.unwrap_theta(np.array([80.0, 89.0, -88.0, -70.0, 85.0]))
    np.testing.assert_allclose(got, [80.0, 89.0, 92.0, 110.0, 85.0])
    assert np.all(np.abs(np.diff(got)) < 90)


def test_backward_difference_copies_the_first():
    np.testing.assert_allclose(F.backward_difference([1.0, 3.0, 6.0]), [2.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        F.backward_difference([1.0])


@pytest.mark.parametrize("deg", [0.0, 17.0, 45.0, 71.0, -38.0])
def test_soft_mask_features_are_subpixel(deg):
    # Render the coverage of a known outline and measure it back: the pixel grid must not show.
    poly = rect(40.3, 37.8, 41.0, 17.0, deg)
    alpha = coverage(poly[None], 0, 0, 80, 80)
    want = F.polygon_features(poly)
    got = F.alpha_features(alpha)
    assert got["area"] == pytest.approx(want["area"], rel=2e-3)
    assert got["cx"] == pytest.approx(want["cx"], abs=0.02)
    assert got["cy"] == pytest.approx(want["cy"], abs=0.02)
    assert got["theta"] == pytest.approx(want["theta"], abs=0.05)
    # straight sides: the half-coverage isoline is the side itself; at a pixel-sharp corner, the interpolation
    # between saturated pixels puts the isoline up to 0.1 px out
    assert got["l1"] == pytest.approx(want["l1"], abs=0.12)
    assert got["l2"] == pytest.approx(want["l2"], abs=0.12)
    assert got["edge_sigma"] == pytest.approx(0.31, abs=0.2)  # a pixel's area alone: a ramp one pixel wide


def test_alpha_features_use_the_crop_origin():
    alpha = coverage(rect(10.0, 10.0, 8.0, 4.0, 0.0)[None], 0, 0, 20, 20)
    f = F.alpha_features(alpha, origin=(100.0, 200.0))
    assert (f["cx"], f["cy"]) == pytest.approx((110.0, 210.0), abs=0.02)


@pytest.mark.parametrize("edge", [3.1, 3.5, 3.75, 4.0, 4.3, 4.9])
@pytest.mark.parametrize("object_on_left", [True, False])
def test_edge_points_of_a_sharp_step_lie_on_the_edge(edge, object_on_left):
    x = np.arange(8) + 0.5
    cov = np.clip(edge - x + 0.5, 0.0, 1.0)  # coverage of pixels by the half-plane x < edge
    alpha = np.tile(cov if object_on_left else 1.0 - cov, (3, 1))
    pts = F.edge_points(alpha, 0.5)
    assert len(pts) == 3
    np.testing.assert_allclose(pts[:, 0], edge, atol=1e-12)
    outward = 1.0 if object_on_left else -1.0
    lower = F.edge_points(alpha, 0.3)  # a lower level lies outside a sharp edge by 0.5 - level
    np.testing.assert_allclose(lower[:, 0], edge + outward * 0.2, atol=1e-12)


def test_coverage_is_exact_for_pixel_aligned_squares():
    alpha = coverage(np.array([[[2.0, 3.0], [6.0, 3.0], [6.0, 5.0], [2.0, 5.0]]]), 0, 0, 10, 10)
    assert alpha.sum() == pytest.approx(8.0, abs=1e-6)
    assert alpha[3:5, 2:6].min() == pytest.approx(1.0)


def test_recentre_theta_moves_the_mean_into_the_principal_range():
    np.testing.assert_allclose(F.recentre_theta([170.0, 175.0, 185.0]), [-10.0, -5.0, 5.0])
    np.testing.assert_allclose(F.recentre_theta([-90.0]), [90.0])  # (-90, 90]: -90 is outside
    np.testing.assert_allclose(F.recentre_theta([30.0, 40.0]), [30.0, 40.0])
    np.testing.assert_allclose(F.recentre_theta([400.0]), [40.0])


def _leaf_outline(index, deg, scale=36.0, centre=(60.3, 57.8)):
    from leafusd.synth import leaf_model

    r = np.radians(deg)
    rot = np.array([[np.cos(r), -np.sin(r)], [np.sin(r), np.cos(r)]])
    return (leaf_model(index).outline @ rot.T) * [scale, -scale] + centre


def _edge_profiles(poly):
    """The same outline's coverage with three edge profiles: the pixel's box, a Gaussian lens, a JPEG codec."""
    import cv2

    box = coverage(poly[None], 0, 0, 120, 116)
    gauss = cv2.GaussianBlur(box, (0, 0), 1.0)
    ok, enc = cv2.imencode(".jpg", (70 + 120 * box).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 70])
    jpeg = np.clip((cv2.imdecode(enc, cv2.IMREAD_GRAYSCALE).astype(np.float32) - 70) / 120, 0, 1)
    return {"box": box, "gaussian": gauss, "jpeg": np.where(jpeg < 0.03, 0.0, jpeg)}


@pytest.mark.parametrize("profile", ["box", "gaussian", "jpeg"])
def test_extents_have_no_level_fitted_to_one_edge_profile(profile):
    # Maple outlines at several turns, each with the same edges as a box filter, a lens or a codec makes them:
    # the half-coverage extents with the curvature correction find l1 and l2 within 0.5 px on all three.
    err = []
    for index in range(0, 8, 2):
        for deg in (0.0, 33.0, 71.0, 122.0):
            poly = _leaf_outline(index, deg)
            want = F.polygon_features(poly)
            got = F.alpha_features(_edge_profiles(poly)[profile])
            err.append((got["l1"] - want["l1"], got["l2"] - want["l2"]))
    err = np.abs(np.array(err))
    assert np.median(err[:, 0]) <= 0.5 and np.median(err[:, 1]) <= 0.5
    assert err.max() <= 1.0


def test_a_blurred_disc_is_restored_to_its_diameter():
    import cv2

    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    radius, sigma = 12.0, 1.6
    disc = np.c_[40.2 + radius * np.cos(t), 39.7 + radius * np.sin(t)]
    sharp = coverage(disc[None], 0, 0, 80, 80)
    blurred = cv2.GaussianBlur(sharp, (0, 0), sigma)
    raw = F.axis_extents(F.edge_points(blurred, 0.5), 0.0)[0]
    assert raw < 2 * radius - 0.08  # the blur shrinks the disc's half-coverage isoline
    got = F.alpha_features(blurred)
    assert got["edge_sigma"] == pytest.approx(np.hypot(sigma, 0.29), abs=0.15)
    assert got["l1"] == pytest.approx(2 * radius, abs=0.05)
    assert F.end_retreat(1 / radius, sigma) == pytest.approx(sigma**2 / (2 * radius))


@pytest.mark.parametrize("deg", [0.0, 22.0, 45.0, 67.0])
def test_edge_width_does_not_depend_on_the_outlines_direction(deg):
    import cv2

    poly = rect(60.3, 57.8, 70.0, 24.0, deg)
    blurred = cv2.GaussianBlur(coverage(poly[None], 0, 0, 120, 116), (0, 0), 2.0)
    assert F.edge_width(blurred) == pytest.approx(np.hypot(2.0, 0.29), rel=0.06)
    got, want = F.alpha_features(blurred), F.polygon_features(poly)
    assert abs(got["l1"] - want["l1"]) <= 0.5 and abs(got["l2"] - want["l2"]) <= 0.5


def test_the_features_load_no_other_part_of_leafusd():
    """Per-frame maths only: the documents' checks and records (leafusd.records) and file I/O stay out of it."""
    import subprocess
    import sys

    code = "import sys, leafusd.features\nprint(*sorted(m for m in sys.modules if m.startswith('leafusd')))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["leafusd", "leafusd.features"]


@pytest.mark.parametrize("deg", [0.0, 30.0])
def test_the_smear_across_the_edges_is_the_motion_along_their_normals(deg):
    import cv2

    # a 70x14 rectangle: of its outline 2x14 px are normal to the long axis, 2x70 px along it (normal across)
    poly = rect(60.3, 57.8, 70.0, 14.0, deg)
    mask = cv2.GaussianBlur(coverage(poly[None], 0, 0, 120, 116), (0, 0), 0.8)
    t = np.radians(deg)
    along, across = 8.0 * np.array([np.cos(t), -np.sin(t)]), 8.0 * np.array([np.sin(t), np.cos(t)])
    # moving along its long axis only the two ends (28 of 168 px) are smeared across, by the whole box
    assert F.smear_variance(mask, tuple(along)) == pytest.approx(64.0 / 12.0 * 28.0 / 168.0, rel=0.12)
    assert F.smear_variance(mask, tuple(across)) == pytest.approx(64.0 / 12.0 * 140.0 / 168.0, rel=0.06)
    # an even spread of normals (a disc) gives the average over directions, L²/24
    disc = np.c_[40.2 + 15 * np.cos(np.linspace(0, 2 * np.pi, 400)), 39.7 + 15 * np.sin(np.linspace(0, 2 * np.pi, 400))]
    assert F.smear_variance(coverage(disc[None], 0, 0, 80, 80), (8.0, 0.0)) == pytest.approx(64.0 / 24.0, rel=0.05)
    # a turn by φ about the centre moves a point of the long sides at u along the axis by φ·u across them, and
    # a point of the ends at w across it by φ·w along: (φ²·35²/3 over 140 px, φ²·7²/3 over 28 px) / 168 / 12
    want = 0.01 * (35.0**2 / 3 * 140.0 + 7.0**2 / 3 * 28.0) / 168.0 / 12.0
    assert F.smear_variance(mask, (0.0, 0.0), turn=0.1, centre=(60.3, 57.8)) == pytest.approx(want, rel=0.08)


def test_the_edge_blur_left_after_a_motion_along_the_axis_is_the_lens():
    import cv2

    # an ellipse (40 x 12 px, long axis along x) smeared by an 8-px box along its axis, then a Gaussian of 0.8 px:
    # its long sides are not smeared across, so the edge blur left once the box is taken out is that Gaussian
    # and the pixel's box (L²/24 taken off the whole outline left 0.29, the pixel's alone)
    motion = (8.0, 0.0)
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    steps = (np.arange(33) + 0.5) / 33 - 0.5
    outlines = [np.c_[60.2 + s * motion[0] + 20 * np.cos(t), 40.7 + s * motion[1] + 6 * np.sin(t)] for s in steps]
    smeared = np.mean([coverage(p[None], 0, 0, 120, 80) for p in outlines], axis=0)
    mask = cv2.GaussianBlur(smeared.astype(np.float32), (0, 0), 0.8)
    assert F.alpha_features(mask, blur=motion)["edge_sigma"] == pytest.approx(np.hypot(0.8, 0.29), abs=0.2)


def _smeared_ellipse(motion, deg=44.0, a=24.0, b=10.0):
    """An ellipse (2a x 2b px, its long axis at ``deg``) smeared by a box of ``motion`` px, as a coverage."""
    t, r = np.linspace(0, 2 * np.pi, 400, endpoint=False), np.radians(deg)
    u, v = a * np.cos(t), b * np.sin(t)
    x, y = 60.2 + u * np.cos(r) - v * np.sin(r), 50.7 - u * np.sin(r) - v * np.cos(r)
    steps = (np.arange(33) + 0.5) / 33 - 0.5
    return np.mean([coverage(np.c_[x + s * motion[0], y + s * motion[1]][None], 0, 0, 120, 100) for s in steps],
                   axis=0)



def _noisy_widths(mask, motion, noise):
    """l2 of ``mask`` with ``noise`` (coverage units) added where it covers anything, five draws."""
    rng = np.random.default_rng(1)
    return [F.alpha_features(np.clip(mask + rng.normal(0.0, noise, mask.shape) * (mask > 0.02), 0.0, 1.0),
                             blur=motion)["l2"] for _ in range(5)]


def test_a_smeared_ellipse_is_restored_to_its_size():
    motion = (0.0, 4.6)
    got = F.alpha_features(_smeared_ellipse(motion), blur=motion)
    assert got["l1"] == pytest.approx(48.0, abs=0.25) and got["l2"] == pytest.approx(20.0, abs=0.25)
    # unsmeared, the coverage's noise (2 DN on 70 DN of contrast) leaves the width alone
    widths = _noisy_widths(_smeared_ellipse((0.0, 0.0)), (0.0, 0.0), 2.0 / 70.0)
    assert abs(np.median(widths) - 20.0) <= 0.1, widths


@pytest.mark.xfail(strict=True, reason="known (issue 22): under a smear the restoration amplifies the coverage's "
                                       "noise and the extents, the outermost edge points, grow with it: l2 +0.9 to "
                                       "+1.5 px at 2 DN of noise on 70 DN of contrast, the likely cause of the "
                                       "extractor's l2 excess on a smeared plain ellipse (+0.74 px, against +0.23 "
                                       "from its exact coverage)")
def test_a_smeared_ellipse_keeps_its_size_under_the_noise():
    motion = (0.0, 4.6)
    widths = _noisy_widths(_smeared_ellipse(motion), motion, 2.0 / 70.0)
    assert abs(np.median(widths) - 20.0) <= 0.25, widths
