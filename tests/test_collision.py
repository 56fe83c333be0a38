"""Footprint contact tests against hand geometry and an independent polygon reference."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from agentd.core.types import Footprint
from agentd.sim.collision import (
    WallGrid,
    footprint_polygons,
    robot_robot_contacts,
    robot_wall_contacts,
)

SQ = Footprint(1.0, 1.0)  # 1 × 1 m square centred on the base link
R45 = math.pi / 4


def rr(p1: tuple[float, float, float], p2: tuple[float, float, float], f1=SQ, f2=SQ) -> bool:
    return robot_robot_contacts(np.array([p1, p2]), [f1, f2]) == {(0, 1)}


# --------------------------------------------------------------------------- polygons


def test_footprint_polygons_offset_and_rotation() -> None:
    car = Footprint(length=1.0, width=0.5, base_link_offset=0.3)  # body x ∈ [−0.2, 0.8], y ∈ [−0.25, 0.25]
    poly = footprint_polygons(np.array([[1.0, 2.0, math.pi / 2], [0.0, 0.0, 0.0]]), [car, SQ])
    assert poly.shape == (2, 4, 2)
    # facing +y: body (x, y) → map (1 − y, 2 + x); corners front-left, rear-left, rear-right, front-right
    expected = np.array([[0.75, 2.8], [0.75, 1.8], [1.25, 1.8], [1.25, 2.8]])
    np.testing.assert_allclose(poly[0], expected, atol=1e-12)
    np.testing.assert_allclose(poly[1], [[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]], atol=1e-12)


# --------------------------------------------------------------------------- robot–robot


def test_axis_aligned_squares() -> None:
    assert not rr((0, 0, 0), (1.05, 0, 0))
    assert rr((0, 0, 0), (0.95, 0, 0))
    assert not rr((0, 0, 0), (1.0, 0, 0))  # touching is no contact
    assert not rr((0, 0, 0), (1.0 - 5e-10, 0, 0))  # within the 1e-9 touch tolerance
    assert rr((0, 0, 0), (1.0 - 1e-6, 0, 0))
    assert not rr((0, 0, 0), (0.0, 1.05, 0))
    assert rr((0, 0, 0), (0.9, 0.9, 0))  # corner overlap 0.1 × 0.1


def test_rotated_square_against_axis_aligned() -> None:
    # rotated by 45° the square reaches its half-diagonal √2/2 ≈ 0.7071 along x: 0.5 + 0.7071 = 1.2071
    assert rr((0, 0, 0), (1.2, 0, R45))
    assert not rr((0, 0, 0), (1.25, 0, R45))
    # B's corner exactly on A's right edge: only A's x axis separates them, and touching is no contact
    assert not rr((0, 0, 0), (0.5 + math.sqrt(0.5), 0, R45))
    assert not rr((0.5 + math.sqrt(0.5), 0, R45), (0, 0, 0))
    assert rr((0, 0, 0), (0.5 + math.sqrt(0.5) - 1e-6, 0, R45))
    # B rotated at (d, d): its edge facing A is the line x + y = 2d − √2/2; A's corner has x + y = 1.
    # d = 0.9: 1.093 > 1 → separated (although bounding boxes and circumcircles overlap)
    assert not rr((0, 0, 0), (0.9, 0.9, R45))
    assert rr((0, 0, 0), (0.8, 0.8, R45))  # 0.893 < 1


def test_both_rotated_and_offset_footprints() -> None:
    # both at 45°: aligned with each other, separation along the diagonal axes is d·cos45 vs 1
    assert rr((0, 0, R45), (1.2, 0, R45))  # 0.849 < 1
    assert not rr((0, 0, R45), (1.45, 0, R45))  # 1.025 > 1
    car = Footprint(length=1.0, width=0.5, base_link_offset=0.3)
    # facing +x the car's body reaches x = 0.8 and overlaps the square x ∈ [0.25, 1.25]; facing −x
    # it reaches only x = 0.2
    assert rr((0, 0, 0), (0.75, 0, 0), car, SQ)
    assert not rr((0, 0, math.pi), (0.75, 0, 0), car, SQ)


def test_contacts_many_robots() -> None:
    poses = np.array([[0, 0, 0], [0.9, 0, 0], [5, 5, 0], [5.5, 5.5, 0.3], [-0.3, 0.95, 0.0]])
    assert robot_robot_contacts(poses, [SQ] * 5) == {(0, 1), (2, 3), (0, 4)}
    assert robot_robot_contacts(np.zeros((1, 3)), [SQ]) == set()


# --------------------------------------------------------------------------- independent reference


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _segments_cross(p1, p2, q1, q2) -> bool:
    d1, d2 = _cross(q1, q2, p1), _cross(q1, q2, p2)
    d3, d4 = _cross(p1, p2, q1), _cross(p1, p2, q2)
    return (d1 > 0) != (d2 > 0) and (d3 > 0) != (d4 > 0)


def _inside(poly: np.ndarray, p: np.ndarray) -> bool:  # convex, counter-clockwise
    return all(_cross(poly[k], poly[(k + 1) % 4], p) > 0 for k in range(4))


def _ref_polys_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    if any(_segments_cross(a[i], a[(i + 1) % 4], b[j], b[(j + 1) % 4]) for i in range(4) for j in range(4)):
        return True
    return _inside(a, b[0]) or _inside(b, a[0])


def _ref_seg_hits_poly(poly: np.ndarray, p: np.ndarray, q: np.ndarray) -> bool:
    if _inside(poly, p) or _inside(poly, q):
        return True
    return any(_segments_cross(p, q, poly[k], poly[(k + 1) % 4]) for k in range(4))


def test_robot_robot_matches_polygon_reference() -> None:
    rng = np.random.default_rng(1)
    n = 12
    for _ in range(40):
        poses = np.column_stack([rng.uniform(0, 3, n), rng.uniform(0, 3, n), rng.uniform(-4, 4, n)])
        fps = [
            Footprint(rng.uniform(0.2, 1.2), rng.uniform(0.2, 0.8), rng.uniform(-0.3, 0.3)) for _ in range(n)
        ]
        polys = footprint_polygons(poses, fps)
        ref = {(i, j) for i in range(n) for j in range(i + 1, n) if _ref_polys_overlap(polys[i], polys[j])}
        assert robot_robot_contacts(poses, fps) == ref


def test_robot_wall_matches_polygon_reference_and_grid() -> None:
    rng = np.random.default_rng(2)
    a = rng.uniform(-5, 5, (300, 2))
    ang = rng.uniform(0, 2 * np.pi, 300)
    length = rng.exponential(1.0, 300)
    walls = np.column_stack([a, a + length[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])])
    grid = WallGrid(walls, cell_size=0.7)
    for _ in range(20):
        n = 30
        poses = np.column_stack([rng.uniform(-6, 6, n), rng.uniform(-6, 6, n), rng.uniform(-4, 4, n)])
        fps = [
            Footprint(rng.uniform(0.2, 1.5), rng.uniform(0.2, 0.8), rng.uniform(-0.3, 0.3)) for _ in range(n)
        ]
        polys = footprint_polygons(poses, fps)
        ref = {i for i in range(n) if any(_ref_seg_hits_poly(polys[i], w[:2], w[2:]) for w in walls)}
        assert robot_wall_contacts(poses, fps, walls) == ref
        assert robot_wall_contacts(poses, fps, walls, grid) == ref


# --------------------------------------------------------------------------- robot–wall hand cases


def test_wall_through_middle_and_inside() -> None:
    pose = np.array([[0.0, 0.0, 0.0]])
    assert robot_wall_contacts(pose, [SQ], np.array([[-2.0, 0.0, 2.0, 0.0]])) == {0}  # through the middle
    assert robot_wall_contacts(pose, [SQ], np.array([[-0.1, -0.1, 0.1, 0.1]])) == {0}  # fully inside
    assert robot_wall_contacts(pose, [SQ], np.array([[0.6, -2.0, 0.6, 2.0]])) == set()  # beside
    assert robot_wall_contacts(pose, [SQ], np.array([[0.5, -2.0, 0.5, 2.0]])) == set()  # touching an edge
    assert robot_wall_contacts(pose, [SQ], np.array([[0.49, -2.0, 0.49, 2.0]])) == {0}
    # cutting the corner (x + y = 0.9 < 1) vs missing it (x + y = 1.05), endpoints outside both times
    assert robot_wall_contacts(pose, [SQ], np.array([[0.3, 0.6, 0.6, 0.3]])) == {0}
    assert robot_wall_contacts(pose, [SQ], np.array([[0.35, 0.7, 0.7, 0.35]])) == set()
    # rotated 45° the square reaches x = 0.707
    assert robot_wall_contacts(np.array([[0.0, 0.0, R45]]), [SQ], np.array([[0.6, -2.0, 0.6, 2.0]])) == {0}


def test_wall_contacts_many_robots_and_degenerate_inputs() -> None:
    walls = np.array([[-10.0, 0.0, 10.0, 0.0], [3.0, -5.0, 3.0, 5.0]])
    poses = np.array([[0.0, 0.3, 0.0], [0.0, 2.0, 0.0], [3.2, 2.0, 0.0], [100.0, 100.0, 0.0]])
    grid = WallGrid(walls)
    for idx in (None, grid):
        assert robot_wall_contacts(poses, [SQ] * 4, walls, idx) == {0, 2}
    assert robot_wall_contacts(poses, [SQ] * 4, np.zeros((0, 4))) == set()
    assert robot_wall_contacts(poses, [SQ] * 4, np.zeros((0, 4)), WallGrid(np.zeros((0, 4)))) == set()
    with pytest.raises(ValueError):
        robot_wall_contacts(poses, [SQ] * 4, walls, WallGrid(walls[:1]))


def test_wallgrid_large_map_smoke() -> None:
    """Thousands of short segments (GDC3 has 6444): grid agrees with brute force; prints timing."""
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 80, (6444, 2))
    walls = np.hstack([a, a + rng.normal(0, 0.8, (6444, 2))])
    t0 = time.perf_counter()
    grid = WallGrid(walls)
    build = time.perf_counter() - t0
    n = 50
    fps = [Footprint(0.53, 0.24, 0.1)] * n
    poses = np.column_stack([rng.uniform(0, 80, n), rng.uniform(0, 80, n), rng.uniform(-3, 3, n)])
    expected = robot_wall_contacts(poses, fps, walls)
    t0 = time.perf_counter()
    for _ in range(20):
        got = robot_wall_contacts(poses, fps, walls, grid)
    per_call = (time.perf_counter() - t0) / 20
    assert got == expected
    assert len(expected) > 0
    print(f"WallGrid build {build * 1e3:.1f} ms; 50 robots × 6444 walls: {per_call * 1e3:.2f} ms/call")
