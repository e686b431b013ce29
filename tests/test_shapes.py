"""Shapes: outlines, mass properties from the shape, attachment points, triangulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coop_manip.geometry import shapes
from coop_manip.geometry.shapes import counter_clockwise, triangulate


@pytest.mark.parametrize(
    ("shape", "size", "area", "second"),
    [
        ("rectangle", (1.0, 0.6), 0.6, (1.0 / 12, 0.36 / 12)),
        ("disc", (0.4,), math.pi * 0.16, (0.04, 0.04)),
    ],
)
def test_mass_properties_match_the_closed_forms(shape, size, area, second) -> None:
    outline = shapes.shape_outline(shape, size, disc_segments=720)
    props = shapes.mass_properties(outline, mass=2.0)
    assert props.area == pytest.approx(area, rel=1e-4)
    np.testing.assert_allclose(props.second_moment, second, rtol=1e-4)
    assert props.inertia == pytest.approx(2.0 * sum(second), rel=1e-4)
    np.testing.assert_allclose(props.centroid, 0.0, atol=1e-12)


def test_piano_outline_is_centred_on_its_centroid() -> None:
    outline = shapes.shape_outline("piano", (1.5, 1.4))
    props = shapes.mass_properties(outline, mass=300.0)
    np.testing.assert_allclose(props.centroid, 0.0, atol=1e-12)
    assert 0 < props.area < 1.5 * 1.4


def test_zero_area_is_refused() -> None:
    with pytest.raises(ValueError, match="zero area"):
        shapes.polygon_centroid(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]))


def test_uniform_points_are_equally_spaced_along_the_perimeter() -> None:
    outline = shapes.shape_outline("rectangle", (1.0, 0.6))
    points, normals = shapes.perimeter_points(outline, 8, centrosymmetric=False)
    gaps = np.linalg.norm(np.diff(np.vstack([points, points[:1]]), axis=0), axis=1)
    assert gaps.max() <= 3.2 / 8 + 1e-12  # a chord never exceeds the arc length
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
    assert np.all(np.einsum("ij,ij->i", points, normals) > 0)  # outward


def test_concave_corner_keep_out_is_where_a_base_clears_the_notch() -> None:
    # The L's inner corner is a right-angled notch: a base of radius r whose centre sits h
    # out from its edge clears the bisector, and so the bases on the other edge, from
    # sqrt(2) r + h along the edge; convex corners keep nothing out.
    l_shape = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    keep = shapes.corner_keep_out(l_shape, 0.1, 0.12)
    np.testing.assert_allclose(keep, [0, 0, 0, math.sqrt(2) * 0.1 + 0.12, 0, 0], atol=1e-12)


@pytest.mark.parametrize("count", [20, 50, 100])
def test_uniform_placement_skips_the_inner_corner_when_bases_would_overlap(count) -> None:
    # Equal arc-length spacing puts a base in the L's notch; the placement then leaves the
    # corner's keep-out free and spaces the robots along the rest, none overlapping.
    radius = 0.6 / math.sqrt(count)
    outline = shapes.shape_outline("l-shape", (1.0, 0.8))
    perimeter = np.linalg.norm(np.roll(outline, -1, axis=0) - outline, axis=1).sum()
    outline = outline * max(1.0, count * 4.2 * radius / perimeter)  # 4.2 radii of rim each
    offset = radius + 0.02
    plain, plain_normals = shapes.perimeter_points(outline, count, centrosymmetric=False)
    assert shapes.overlaps(plain + offset * plain_normals, radius, outline) is not None
    points, normals = shapes.perimeter_points(
        outline, count, centrosymmetric=False, radius=radius, offset=offset
    )
    assert shapes.overlaps(points + offset * normals, radius, outline) is None
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)


def test_an_outline_left_no_room_by_its_corners_is_refused() -> None:
    notch = np.array([[0, 0], [1, 0], [1, 1], [0.99, 0.02], [0, 1]], dtype=float)  # a sliver
    keep = shapes.corner_keep_out(notch, 5.0, 5.0)
    with pytest.raises(ValueError, match="no room for robots"):
        shapes._points_at(notch, np.arange(4) / 4, keep)


def test_triangulation_of_a_concave_outline() -> None:
    l_shape = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    tris = triangulate(l_shape).tolist()
    assert len(tris) == 4

    def area(a: int, b: int, c: int) -> float:
        (x1, y1), (x2, y2) = l_shape[b] - l_shape[a], l_shape[c] - l_shape[a]
        return 0.5 * (x1 * y2 - x2 * y1)

    assert all(area(*tri) > 0 for tri in tris)
    assert sum(area(*tri) for tri in tris) == pytest.approx(3.0)
    clockwise = counter_clockwise(l_shape[::-1])
    np.testing.assert_array_equal(clockwise, l_shape[::-1][::-1])


@pytest.mark.parametrize("shape", ["rectangle", "disc", "piano", "polygon", "l-shape"])
def test_skids_are_a_power_of_two_of_equal_cells_inside_the_outline(shape: str) -> None:
    """About one skid per spacing^2 (a power of two, at least 8), each inside the outline;
    a rectangle gets a mirror-symmetric layout (up to 64 skids)."""
    outline = shapes.shape_outline(
        shape, {"disc": (0.5,), "polygon": (0.5,)}.get(shape, (1.2, 0.9))
    )
    for spacing in (0.05, 0.2, 10.0):
        points = shapes.support_points(outline, spacing)
        area = shapes.polygon_area(outline)
        expected = max(8, 2 ** round(math.log2(area / spacing**2)))
        assert len(points) == expected
        assert shapes.point_in_polygon(points, outline).all()
        if shape == "rectangle" and len(points) <= 64:  # mirror-symmetric in x and y
            for mirror in ([-1.0, 1.0], [1.0, -1.0]):
                gaps = np.linalg.norm(points[:, None] * mirror - points[None], axis=2).min(1)
                assert gaps.max() < 1e-9


def test_too_many_skids_are_refused() -> None:
    outline = shapes.shape_outline("rectangle", (1.0, 0.6))
    with pytest.raises(ValueError, match=r"use a larger object\.skid_spacing"):
        shapes.support_points(outline, 0.001)
