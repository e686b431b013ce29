"""Planar object shapes: outlines, mass properties and attachment points.

    outline = shape_outline("rectangle", (1.0, 0.6))      # (K, 2) counter-clockwise, metres
    props = mass_properties(outline, mass=2.0)            # area, centroid, J about the centroid
    r = perimeter_points(outline, 4, centrosymmetric=True)  # attachment points r_i

Everything is in the object frame with the origin at the centroid (the centre of mass of a
uniform slab), so that Assumption 3 reads sum(r_i) = 0.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

SHAPES = ("rectangle", "disc", "piano", "polygon", "l-shape", "vertices")

# A grand piano's outline seen from above, in units of (length, width): the straight spine on
# the left (y = -0.5), the keyboard at the front (x = -0.5) and the curved bentside.
_PIANO_UNIT = np.array(
    [
        [-0.50, -0.50],
        [0.50, -0.50],
        [0.50, -0.38],
        [0.42, -0.26],
        [0.28, -0.12],
        [0.12, 0.02],
        [-0.02, 0.16],
        [-0.14, 0.34],
        [-0.26, 0.46],
        [-0.38, 0.50],
        [-0.50, 0.50],
    ]
)


@dataclass(frozen=True)
class MassProperties:
    """Mass properties of a uniform planar slab about its centroid."""

    area: float  # m^2
    centroid: np.ndarray  # (2,) in the frame the outline was given in
    second_moment: np.ndarray  # (2,) mean x^2 and mean y^2 about the centroid, m^2
    mass: float  # kg
    inertia: float  # J, kg m^2, about the vertical axis through the centroid


def shape_outline(
    shape: str,
    size: tuple[float, ...],
    *,
    disc_segments: int = 48,
    sides: int = 6,
    vertices: np.ndarray | None = None,
) -> np.ndarray:
    """The counter-clockwise outline (K, 2) of a named shape, centred on its centroid.

    `polygon` is regular with `sides` sides and circumradius size[0]; `l-shape` is a
    size[0] x size[1] rectangle with its (+x, +y) quarter cut away; `vertices` is the given
    outline scaled by size[0] (checked by `check_outline`)."""
    if shape == "rectangle":
        length, width = size
        outline = 0.5 * np.array(
            [[-length, -width], [length, -width], [length, width], [-length, width]]
        )
    elif shape == "disc":
        (radius,) = size
        angle = np.linspace(0.0, 2.0 * np.pi, disc_segments, endpoint=False)
        outline = radius * np.column_stack([np.cos(angle), np.sin(angle)])
    elif shape == "piano":
        length, width = size
        outline = _PIANO_UNIT * np.array([length, width])
    elif shape == "polygon":
        (radius,) = size
        angle = 2.0 * np.pi * np.arange(sides) / sides
        outline = radius * np.column_stack([np.cos(angle), np.sin(angle)])
    elif shape == "l-shape":
        length, width = size
        outline = np.array(
            [[0, 0], [1, 0], [1, 0.5], [0.5, 0.5], [0.5, 1], [0, 1]], dtype=float
        ) * np.array([length, width])
    elif shape == "vertices":
        if vertices is None:
            raise ValueError("shape 'vertices' needs the vertices")
        outline = check_outline(np.asarray(vertices, dtype=float)) * size[0]
    else:
        raise ValueError(f"unknown shape {shape!r} (known: {', '.join(SHAPES)})")
    return outline - polygon_centroid(outline)


def check_outline(outline: np.ndarray) -> np.ndarray:
    """A simple polygon's outline as a counter-clockwise (K, 2) array, or a ValueError.

    Refused, each with a one-line reason: fewer than 3 vertices, non-finite coordinates,
    repeated consecutive vertices, zero area, and self-intersecting outlines (two edges that
    are not neighbours touch or cross, or come closer than TOUCH_TOLERANCE times the
    outline's size: an outline that touches itself at a point has no meaningful inertia).
    """
    points = np.asarray(outline, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2 or len(points) < 3:
        raise ValueError(f"an outline needs at least 3 (x, y) vertices, got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("the outline has non-finite coordinates")
    edges = np.roll(points, -1, axis=0) - points
    lengths = np.linalg.norm(edges, axis=1)
    scale = float(np.max(np.abs(points))) or 1.0
    if np.any(lengths <= 1e-12 * scale):
        raise ValueError("the outline repeats a vertex (an edge of zero length)")
    k = len(points)
    near = TOUCH_TOLERANCE * scale
    for i in range(k):
        for j in range(i + 2, k):
            if i == 0 and j == k - 1:
                continue  # neighbours through the closing edge
            a, b, c, d = points[i], points[i + 1], points[j], points[(j + 1) % k]
            if _segments_touch(a, b, c, d) or _segments_distance(a, b, c, d) <= near:
                raise ValueError(f"the outline intersects itself (edges {i} and {j})")
    area = polygon_area(points)
    if abs(area) <= max(1e-12 * scale * scale, MINIMUM_AREA):
        raise ValueError("the outline has zero area")
    return points if area > 0 else points[::-1].copy()


# The least area of an outline, m^2 (what `polygon_centroid` can divide by).
MINIMUM_AREA = 1e-12
# Two edges of an outline that are not neighbours must stay this far apart, relative to the
# outline's size (its largest coordinate).
TOUCH_TOLERANCE = 1e-9


def _segments_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> float:
    """The distance between segments ab and cd when they do not cross: the least distance
    of an end point to the other segment."""

    def to_segment(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> float:
        edge = r - q
        length = float(edge @ edge)
        t = 0.0 if length == 0.0 else min(max(float((p - q) @ edge) / length, 0.0), 1.0)
        return float(np.hypot(*(p - q - t * edge)))

    return min(to_segment(a, c, d), to_segment(b, c, d), to_segment(c, a, b), to_segment(d, a, b))


def _segments_touch(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> bool:
    def orient(p, q, r) -> float:
        return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    def on_segment(p, q, r) -> bool:  # r on segment pq, given collinear
        return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(
            p[1], q[1]
        )

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if (o1 > 0) != (o2 > 0) and (o3 > 0) != (o4 > 0) and o1 * o2 < 0 and o3 * o4 < 0:
        return True
    return (
        (o1 == 0 and on_segment(a, b, c))
        or (o2 == 0 and on_segment(a, b, d))
        or (o3 == 0 and on_segment(c, d, a))
        or (o4 == 0 and on_segment(c, d, b))
    )


def polygon_area(outline: np.ndarray) -> float:
    """Signed area (positive when counter-clockwise)."""
    x, y = outline[:, 0], outline[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def polygon_centroid(outline: np.ndarray) -> np.ndarray:
    """Centroid of a simple polygon."""
    x, y = outline[:, 0], outline[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    area = 0.5 * np.sum(cross)
    if abs(area) < MINIMUM_AREA:
        raise ValueError("the outline has zero area")
    cx = np.sum((x + np.roll(x, -1)) * cross) / (6.0 * area)
    cy = np.sum((y + np.roll(y, -1)) * cross) / (6.0 * area)
    return np.array([cx, cy])


def mass_properties(
    outline: np.ndarray, mass: float, *, com_offset: np.ndarray | None = None
) -> MassProperties:
    """Area, centroid and polar moment of inertia J of a slab with this outline.

    Uniform by default. With `com_offset` d (the centre of mass d away from the centroid),
    the second moments and J are taken about the centre of mass by the parallel-axis
    theorem (J_com = J_centroid - M*|d|^2); a ValueError if d is too far for that to stay
    positive."""
    area = polygon_area(outline)
    if area <= 0:
        raise ValueError("the outline must be counter-clockwise with positive area")
    centroid = polygon_centroid(outline)
    p = outline - centroid
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    # Second moments of area about the centroid (standard polygon formulas).
    ixx = np.sum((y**2 + y * yn + yn**2) * cross) / 12.0  # integral of y^2
    iyy = np.sum((x**2 + x * xn + xn**2) * cross) / 12.0  # integral of x^2
    second_moment = np.array([iyy, ixx]) / area
    if com_offset is not None and np.any(com_offset):
        second_moment = second_moment - np.asarray(com_offset, dtype=float) ** 2
        if np.any(second_moment <= 0):
            raise ValueError(
                f"object.com_offset {list(map(float, com_offset))} m is too far from the "
                "centroid for this shape (the inertia about it would not be positive)"
            )
    return MassProperties(
        area=area,
        centroid=centroid,
        second_moment=second_moment,
        mass=mass,
        inertia=mass * float(np.sum(second_moment)),
    )


def point_in_polygon(points: np.ndarray, outline: np.ndarray) -> np.ndarray:
    """Boolean mask of the points (M, 2) strictly inside the outline (ray casting)."""
    x, y = points[:, 0][:, None], points[:, 1][:, None]
    x0, y0 = outline[:, 0][None, :], outline[:, 1][None, :]
    x1, y1 = np.roll(outline[:, 0], -1)[None, :], np.roll(outline[:, 1], -1)[None, :]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.sum(crosses & (x < x_at), axis=1) % 2 == 1


class NotCentrosymmetric(ValueError):
    """Centrosymmetric placement is impossible here (`imbalance`: |sum r_i|, m)."""

    def __init__(self, message: str, imbalance: float) -> None:
        super().__init__(message)
        self.imbalance = imbalance


def perimeter_points(
    outline: np.ndarray,
    count: int,
    *,
    centrosymmetric: bool,
    start: float = 0.0,
    radius: float = 0.0,
    offset: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """`count` points equally spaced by arc length along the outline, and outward normals.

    `start` is the arc-length fraction of the first point, measured from the point of the
    outline straight ahead (+x) of the centroid. Given a base `radius` and its `offset` out
    from the outline, where bases so placed would overlap, the arc near each concave corner
    where such a base cannot fit is left out (`corner_keep_out`) and the points are spaced
    along the rest. With `centrosymmetric=True` the points come in opposite pairs (point k
    and point k + count/2 are half the perimeter apart), which on a centrosymmetric outline
    satisfies Assumption 3, sum(r_i) = 0, exactly; a ValueError (`NotCentrosymmetric`) says
    when that cannot hold (odd count on a non-disc, or an outline that is not centrosymmetric).
    """
    if count < 1:
        raise ValueError("count must be >= 1")
    fractions = start + np.arange(count) / count
    points, normals = _points_at(outline, fractions)
    if radius > 0.0 and overlaps(points + offset * normals, radius, outline) is not None:
        keep_out = corner_keep_out(outline, radius, offset)
        points, normals = _points_at(outline, fractions, keep_out)
    if centrosymmetric:
        imbalance = np.linalg.norm(points.sum(axis=0))
        scale = np.max(np.linalg.norm(outline, axis=1))
        if imbalance > 1e-9 * scale * count:
            raise NotCentrosymmetric(
                f"centrosymmetric placement is impossible here: sum r_i = {imbalance:.3g} m "
                "(use an even robot count on a centrosymmetric shape, or placement 'uniform')",
                imbalance,
            )
    return points, normals


# `balanced` placement: the density's grid (samples along the free rim, at least this many)
# and Newton's tolerance on the followers' centroid, relative to the outline's size.
BALANCE_SAMPLES = 8192
BALANCE_TOLERANCE = 1e-10
BALANCE_DENSITY_MINIMUM = 0.5  # the sparsest spacing at most twice the mean


def balanced_points(
    outline: np.ndarray,
    count: int,
    *,
    centre: np.ndarray | None = None,
    circle: float = 0.0,
    radius: float = 0.0,
    offset: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """`count` points along the outline whose followers' grips balance: sum_{i>=2}
    (r_i - centre) = 0, and outward normals.

    The points are equally spaced by a density w(p) = 1 + lambda . (p - centre) along the rim
    (Newton on lambda, 2 unknowns); point 1, the leader's, stays straight ahead (+x) of the
    centroid as in `perimeter_points`. Equal forces at the followers' grips then have no
    moment about `centre` (the centre of mass: the floor's friction acts there), which is
    what Assumption 3 asks of them; the leader cancels the moment of its own force. With
    `circle` > 0 the rim is that exact circle; otherwise the outline, with the concave corners
    left free where bases of `radius` set `offset` out would overlap (`corner_keep_out`).
    A ValueError when no such density exists (2 robots: one follower cannot sit at the
    centre; or the spacing would have to vary more than BALANCE_DENSITY_MINIMUM allows).
    """
    if count < 3:
        raise ValueError(
            "placement 'balanced' needs at least 3 robots: a single follower's grip cannot "
            "balance about the centre"
        )
    centre = np.zeros(2) if centre is None else np.asarray(centre, dtype=float)
    keep_out = None
    if circle <= 0.0 and radius > 0.0:
        points, normals = _points_at(outline, np.arange(count) / count)
        if overlaps(points + offset * normals, radius, outline) is not None:
            keep_out = corner_keep_out(outline, radius, offset)

    def rim(fractions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if circle > 0.0:
            angle = 2.0 * np.pi * fractions
            normals = np.column_stack([np.cos(angle), np.sin(angle)])
            return circle * normals, normals
        return _points_at(outline, fractions, keep_out)

    samples = max(BALANCE_SAMPLES, 16 * count)
    grid = np.arange(samples + 1) / samples
    along = rim(grid[:-1] + 0.5 / samples)[0] - centre
    targets = np.arange(count) / count
    scale = float(np.max(np.linalg.norm(outline - centre, axis=1)))

    def fractions_for(weights: np.ndarray) -> np.ndarray:
        density = 1.0 + along @ weights
        if density.min() < BALANCE_DENSITY_MINIMUM:
            raise ValueError(
                f"placement 'balanced' is impossible for {count} robots on this outline: the "
                "spacing would have to vary more than twofold (use placement 'uniform')"
            )
        cumulative = np.concatenate([[0.0], np.cumsum(density)])
        return np.interp(targets, cumulative / cumulative[-1], grid)

    def imbalance(weights: np.ndarray) -> np.ndarray:
        return rim(fractions_for(weights))[0][1:].mean(axis=0) - centre

    weights = np.zeros(2)
    error = imbalance(weights)
    step = 1e-6 / scale
    for _ in range(30):
        if np.linalg.norm(error) <= BALANCE_TOLERANCE * scale:
            return rim(fractions_for(weights))
        jacobian = np.column_stack(
            [(imbalance(weights + step * e) - error) / step for e in np.eye(2)]
        )
        weights = weights - np.linalg.lstsq(jacobian, error, rcond=None)[0]
        error = imbalance(weights)
    raise ValueError(
        f"placement 'balanced' did not converge for {count} robots on this outline "
        f"(imbalance {np.linalg.norm(error):.3g} m; use placement 'uniform')"
    )


def attachment_points(
    shape: str,
    size: tuple[float, ...],
    outline: np.ndarray,
    count: int,
    placement: str,
    *,
    seed: int = 0,
    attempt: int = 0,
    points: np.ndarray | None = None,
    radius: float = 0.0,
    offset: float = 0.0,
    centre: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Attachment points r_i (count, 2) on the perimeter and their outward normals.

    `centrosymmetric` and `uniform` space the points equally by arc length (a disc uses its
    exact circle: angles 2*pi*k/N, so sum r_i = 0 for every N; where bases of `radius` set
    `offset` out would overlap, they skip the concave corners, see `perimeter_points`);
    `random` draws arc lengths uniformly (seeded; `attempt` draws another layout from the
    same seed); `explicit` moves each of `points` to the nearest perimeter point (a
    ValueError if one is more than 1 cm off the outline); `balanced` warps the equal spacing
    so that the followers' grips balance about `centre`, the centre of mass
    (`balanced_points`).
    """
    if placement in ("centrosymmetric", "uniform"):
        if shape == "disc":
            angle = 2.0 * np.pi * np.arange(count) / count
            normals = np.column_stack([np.cos(angle), np.sin(angle)])
            return size[0] * normals, normals
        return perimeter_points(
            outline,
            count,
            centrosymmetric=placement == "centrosymmetric",
            radius=radius,
            offset=offset,
        )
    if placement == "balanced":
        return balanced_points(
            outline,
            count,
            centre=centre,
            circle=size[0] if shape == "disc" else 0.0,
            radius=radius,
            offset=offset,
        )
    if placement == "random":
        rng = np.random.default_rng([seed, 2, attempt])
        fractions = np.sort(rng.uniform(0.0, 1.0, count))
        return _points_at(outline, fractions)
    if placement == "explicit":
        if points is None or len(points) != count:
            raise ValueError(f"placement explicit needs {count} points")
        return _nearest_on_outline(outline, np.asarray(points, dtype=float))
    raise ValueError(f"unknown placement {placement!r}")


def corner_keep_out(outline: np.ndarray, radius: float, offset: float) -> np.ndarray:
    """Arc length (K,) to leave free on each side of each vertex of a counter-clockwise
    outline for bases of `radius` whose centres sit `offset` out from it: 0 at a convex
    vertex; at a concave one, whose notch opens by phi < pi, a base clears the notch's
    bisector (and so the object and the bases on the other edge) only from
    (radius + offset cos(phi/2)) / sin(phi/2) along its edge."""
    incoming = outline - np.roll(outline, 1, axis=0)
    outgoing = np.roll(outline, -1, axis=0) - outline
    cross = incoming[:, 0] * outgoing[:, 1] - incoming[:, 1] * outgoing[:, 0]
    dot = np.einsum("ij,ij->i", incoming, outgoing)
    turn = np.arctan2(cross, dot)  # the exterior angle, negative at a concave vertex
    opening = np.pi - np.abs(turn)  # phi at a concave vertex
    with np.errstate(divide="ignore"):
        keep = (radius + offset * np.cos(opening / 2.0)) / np.sin(opening / 2.0)
    return np.where(turn < -1e-9, keep, 0.0)


def _free_arc(
    fractions: np.ndarray, perimeter: float, vertex_arc: np.ndarray, keep_out: np.ndarray
) -> np.ndarray:
    """Arc lengths (from the +x point) of `fractions` of the perimeter that is left once
    keep_out[k] on each side of vertex k (at arc length vertex_arc[k]) is taken out."""
    cuts = []
    for centre, half in zip(vertex_arc.tolist(), keep_out.tolist(), strict=True):
        if half <= 0.0:
            continue
        low, length = (centre - half) % perimeter, min(2.0 * half, perimeter)
        cuts += [(low, min(low + length, perimeter))]
        if low + length > perimeter:
            cuts += [(0.0, low + length - perimeter)]
    free, at = [], 0.0
    for low, high in sorted(cuts):
        if low > at:
            free.append((at, low))
        at = max(at, high)
    if at < perimeter:
        free.append((at, perimeter))
    if not free:
        raise ValueError("no room for robots: the concave corners leave none of the outline")
    starts = np.array([low for low, _ in free])
    lengths = np.array([high - low for low, high in free])
    before = np.concatenate([[0.0], np.cumsum(lengths)])
    u = (fractions % 1.0) * before[-1]
    piece = np.clip(np.searchsorted(before, u, side="right") - 1, 0, len(free) - 1)
    return starts[piece] + (u - before[piece])


def _points_at(
    outline: np.ndarray, fractions: np.ndarray, keep_out: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Points at the given arc-length fractions (from the +x point) and outward normals
    (outward for counter-clockwise outlines); with `keep_out` (`corner_keep_out`), fractions
    of the outline left free of those arcs."""
    edges = np.roll(outline, -1, axis=0) - outline
    lengths = np.linalg.norm(edges, axis=1)
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    perimeter = cumulative[-1]
    origin = _arc_length_ahead(outline, edges, cumulative)
    if keep_out is not None and np.any(keep_out > 0.0):
        vertex_arc = (cumulative[:-1] - origin) % perimeter
        ahead = _free_arc(np.asarray(fractions, dtype=float), perimeter, vertex_arc, keep_out)
        s = (origin + ahead) % perimeter
    else:
        s = ((origin / perimeter + fractions) % 1.0) * perimeter
    edge = np.clip(np.searchsorted(cumulative, s, side="right") - 1, 0, len(outline) - 1)
    local = (s - cumulative[edge]) / lengths[edge]
    points = outline[edge] + local[:, None] * edges[edge]
    tangent = edges[edge] / lengths[edge][:, None]
    return points, np.column_stack([tangent[:, 1], -tangent[:, 0]])


def _nearest_on_outline(
    outline: np.ndarray, points: np.ndarray, tolerance: float = 0.01
) -> tuple[np.ndarray, np.ndarray]:
    closest, distance = _closest_on_edges(points, outline)
    edge = np.argmin(distance, axis=1)
    rows = np.arange(len(points))
    off = distance[rows, edge]
    if np.any(off > tolerance):
        k = int(np.argmax(off))
        raise ValueError(
            f"robots.points[{k}] is {off[k]:.3g} m from the object's outline (at most "
            f"{tolerance:g} m allowed)"
        )
    edges = np.roll(outline, -1, axis=0) - outline
    tangent = edges[edge] / np.linalg.norm(edges[edge], axis=1)[:, None]
    return closest[rows, edge], np.column_stack([tangent[:, 1], -tangent[:, 0]])


def overlaps(
    bases: np.ndarray, radius: float, outline: np.ndarray
) -> tuple[int, int, float] | tuple[int, float] | None:
    """The first robot bases (circles of `radius`) that overlap: (i, j, distance) for two
    robots, (i, distance) for a robot and the object, or None. Chunked: fine for 10^4 robots."""
    tolerance = 1e-9
    for start in range(0, len(bases), 512):
        block = bases[start : start + 512]
        distance = np.linalg.norm(block[:, None, :] - bases[None, :, :], axis=2)
        index = np.arange(len(block))
        distance[index, start + index] = np.inf
        distance[:, : start + 1] = np.where(
            np.arange(start + 1)[None, :] <= start + index[:, None],
            np.inf,
            distance[:, : start + 1],
        )
        hit = np.argwhere(distance < 2.0 * radius - tolerance)
        if len(hit):
            i, j = hit[0]
            return int(start + i), int(j), float(distance[i, j])
    inside = point_in_polygon(bases, outline)
    clearance = _distance_to_boundary(bases, outline)
    bad = np.flatnonzero(inside | (clearance < radius - tolerance))
    if len(bad):
        return int(bad[0]), float(clearance[bad[0]])
    return None


def _arc_length_ahead(outline: np.ndarray, edges: np.ndarray, cumulative: np.ndarray) -> float:
    """Arc length at which the ray from the centroid along +x leaves the outline."""
    for k, (p, e) in enumerate(zip(outline, edges, strict=True)):
        if (p[1] <= 0.0 < p[1] + e[1]) or (p[1] + e[1] <= 0.0 < p[1]):
            t = -p[1] / e[1]
            if p[0] + t * e[0] > 0.0:
                return float(cumulative[k] + t * np.linalg.norm(e))
    return 0.0


SUPPORT_MINIMUM = 8  # skids under the smallest slab
SUPPORT_MAXIMUM = 16384  # more would make every physics step slow for no gain in accuracy


def support_points(outline: np.ndarray, spacing: float) -> np.ndarray:
    """Points (K, 2) that stand for a slab pressed uniformly onto the floor, one per K
    equal-area cells, about one per spacing^2 of area.

    K is the power of two nearest area/spacing^2 (at least SUPPORT_MINIMUM), so that a rectangle
    gets a symmetric layout. The cells come from splitting the slab's area in halves
    along its longer extent, again and again. Each point starts at its cell's centroid; all
    are then scaled about the slab's centroid by one factor, so that
    - their mean is the centroid (a slide makes no torque), and
    - their mean distance from it is the slab's own mean distance (a spin in place meets the
      friction torque of the uniform contact, mu*M*g times the mean |r|).
    With equal loads on the points the sliding friction is exact for any layout; the cells
    make the friction of any other motion a quadrature of the uniform contact's. Layouts are
    cached: a sweep builds the same outline many times."""
    outline = np.ascontiguousarray(outline, dtype=float)
    return _support_points(outline.tobytes(), float(spacing)).copy()


@functools.lru_cache(maxsize=64)
def _support_points(outline_bytes: bytes, spacing: float) -> np.ndarray:
    outline = np.frombuffer(outline_bytes, dtype=float).reshape(-1, 2)
    area = polygon_area(outline)
    if area <= 0:
        raise ValueError("the outline must be counter-clockwise with positive area")
    count = max(SUPPORT_MINIMUM, 2 ** max(0, round(math.log2(area / spacing**2))))
    if count > SUPPORT_MAXIMUM:
        raise ValueError(
            f"a spacing of {spacing:g} m puts {count} skids under this {area:.3g} m^2 object, "
            f"more than {SUPPORT_MAXIMUM} (use a larger object.skid_spacing)"
        )
    # the midpoint rule to about 0.02 % of the mean distance (10^4 samples), 36 a cell at least
    pitch = min(math.sqrt(area) / 100.0, math.sqrt(area / count) / 6.0)
    # halving a box of samples then splits between columns or rows, not inside one: a
    # rectangle's layout comes out mirror-symmetric (up to 64 cells)
    samples = _area_samples(outline, pitch, min(count, 64))
    cells: list[np.ndarray] = []
    _bisect(samples, count, cells, 2.0 * pitch)
    centroid = polygon_centroid(outline)
    centres = np.array([cell.mean(axis=0) for cell in cells])
    mean_distance = np.array([np.linalg.norm(cell - centroid, axis=1).mean() for cell in cells])
    offsets = centres - centres.mean(axis=0)
    spread = float(np.sum(np.linalg.norm(offsets, axis=1)))
    scale = float(np.sum(mean_distance)) / spread if spread > 0 else 1.0
    return centroid + scale * offsets


def rectangle_mean_distance(length: float, width: float) -> float:
    """Mean distance of a length x width rectangle's points from its centre (closed form):
    a uniform contact's spin friction is mu*M*g times it."""
    a, b = length / 2.0, width / 2.0
    d = math.hypot(a, b)
    integral = 2 * a * b * d + a**3 * math.log((b + d) / a) + b**3 * math.log((a + d) / b)
    return integral / (6.0 * a * b)


def mean_distance(outline: np.ndarray) -> float:
    """Mean distance of an outline's area from its centroid (the midpoint rule on about 10^4
    samples, as `support_points` takes it): a uniform contact's spin friction is mu*M*g times
    it (`rectangle_mean_distance` in closed form)."""
    outline = np.ascontiguousarray(outline, dtype=float)
    samples = _area_samples(outline, math.sqrt(polygon_area(outline)) / 100.0, 1)
    return float(np.linalg.norm(samples - polygon_centroid(outline), axis=1).mean())


def _area_samples(outline: np.ndarray, pitch: float, multiple: int) -> np.ndarray:
    """The centres, inside the outline, of a grid of cells at most `pitch` wide that fills the
    outline's bounding box (the midpoint rule over the slab's area), a `multiple` of cells
    along each side."""
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    n = np.maximum(np.ceil((hi - lo) / (pitch * multiple)).astype(int), 1) * multiple
    axes = [lo[k] + (np.arange(n[k]) + 0.5) * (hi[k] - lo[k]) / n[k] for k in (0, 1)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    block = max(1, 2_000_000 // len(outline))  # bounds point_in_polygon's (M, K) temporaries
    inside = np.concatenate(
        [point_in_polygon(grid[k : k + block], outline) for k in range(0, len(grid), block)]
    )
    return grid[inside]


def _bisect(points: np.ndarray, count: int, cells: list[np.ndarray], tie: float) -> None:
    """Split `points` into `count` groups of equal size (to one point), appended to `cells`:
    in halves along the longer extent, recursively. Extents within `tie` of each other split
    along x, so that mirror images of a cell split alike (sampling noise does not decide)."""
    if count == 1:
        cells.append(points)
        return
    extent = np.ptp(points, axis=0)
    axis = 1 if extent[1] > extent[0] + tie else 0
    first = count // 2
    n = round(len(points) * first / count)
    order = np.argpartition(points[:, axis], n)
    _bisect(points[order[:n]], first, cells, tie)
    _bisect(points[order[n:]], count - first, cells, tie)


def _closest_on_edges(points: np.ndarray, outline: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closest point of every edge to every point: (M, K, 2) points and (M, K) distances."""
    a = outline[None, :, :]
    ab = np.roll(outline, -1, axis=0)[None, :, :] - a
    p = points[:, None, :]
    t = np.clip(np.sum((p - a) * ab, axis=2) / np.sum(ab * ab, axis=2), 0.0, 1.0)
    closest = a + t[..., None] * ab
    return closest, np.linalg.norm(p - closest, axis=2)


def _distance_to_boundary(points: np.ndarray, outline: np.ndarray) -> np.ndarray:
    return np.min(_closest_on_edges(points, outline)[1], axis=1)


def counter_clockwise(outline: np.ndarray) -> np.ndarray:
    """The outline, reversed if it was given clockwise."""
    return outline if polygon_area(outline) >= 0 else outline[::-1].copy()


def triangulate(outline: np.ndarray) -> np.ndarray:
    """Ear-clipping triangulation of a simple counter-clockwise polygon: (K-2, 3) indices.

    A polygon that is not simple (no ear left) is finished with a fan over what remains.
    """
    pts = np.asarray(outline, dtype=float).tolist()
    idx = list(range(len(pts)))
    triangles: list[tuple[int, int, int]] = []

    def cross(o: int, a: int, b: int) -> float:
        return (pts[a][0] - pts[o][0]) * (pts[b][1] - pts[o][1]) - (pts[a][1] - pts[o][1]) * (
            pts[b][0] - pts[o][0]
        )

    while len(idx) > 3:
        for k in range(len(idx)):
            a, b, c = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            if cross(a, b, c) <= 0:
                continue  # reflex or degenerate corner
            if any(
                cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0
                for p in idx
                if p not in (a, b, c)
            ):
                continue  # another vertex inside the ear
            triangles.append((a, b, c))
            del idx[k]
            break
        else:  # not a simple polygon: fall back to a fan over what is left
            triangles.extend((idx[0], idx[i], idx[i + 1]) for i in range(1, len(idx) - 1))
            return np.array(triangles, dtype=int)
    triangles.append((idx[0], idx[1], idx[2]))
    return np.array(triangles, dtype=int)
