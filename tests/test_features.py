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
    # straight sides: the extents sit 0.5 - EXTENT_LEVEL outside each end (tips are what that level is for)
    pad = 2 * (0.5 - F.EXTENT_LEVEL)
    assert got["l1"] == pytest.approx(want["l1"] + pad, abs=0.1)
    assert got["l2"] == pytest.approx(want["l2"] + pad, abs=0.1)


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
