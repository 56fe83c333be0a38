"""Free path length and clearance against hand-computed cases and a brute-force sweep."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agentd.planner.arcs import Body, arc_points, clearances, free_path_lengths, rollout

POINT = Body(0.0, 0.0, 0.0)
RECT = Body(front=0.3, rear=-0.3, half_width=0.2)


def fpl(c: float, pts: list[tuple[float, float]], body: Body = RECT, cap: float = 10.0) -> float:
    return float(free_path_lengths(np.array([c]), np.array(pts, dtype=float), body, cap)[0])


def test_straight_point_robot_hits_point_on_centreline() -> None:
    assert fpl(0.0, [(2.0, 0.0)], POINT) == pytest.approx(2.0)
    assert fpl(0.0, [(2.0, 0.1)], POINT) == pytest.approx(10.0)  # off the line: never hit


def test_straight_rectangle_hits_with_front_edge() -> None:
    assert fpl(0.0, [(2.0, 0.15)]) == pytest.approx(1.7)  # 2.0 − front 0.3
    assert fpl(0.0, [(2.0, -0.2)]) == pytest.approx(1.7)  # exactly on the side line still touches
    assert fpl(0.0, [(2.0, 0.25)]) == pytest.approx(10.0)  # passes beside


def test_curved_point_robot_quarter_circle() -> None:
    # c = 1 (R = 1, centre (0, 1)): the point (1, 1) is a quarter turn along the arc
    assert fpl(1.0, [(1.0, 1.0)], POINT) == pytest.approx(math.pi / 2)
    # mirrored for a right turn
    assert fpl(-1.0, [(1.0, -1.0)], POINT) == pytest.approx(math.pi / 2)
    # a point on the other side is never reached by a left turn
    assert fpl(1.0, [(1.0, -1.0)], POINT) == pytest.approx(10.0)


def test_curved_rectangle_front_hit() -> None:
    # R = 2; a point on the centreline circle at θ = 1 rad is met by the front edge at α = asin(0.3/2)
    theta = 1.0
    p = (2 * math.sin(theta), 2 - 2 * math.cos(theta))
    assert fpl(0.5, [p]) == pytest.approx(2 * (theta - math.asin(0.3 / 2)), abs=1e-9)


def test_curved_rectangle_side_hit() -> None:
    # R = 2, inner side at radius 1.8; a point at ρ = 1.81 < r2 = hypot(0.3, 1.8) is met by the side
    rho, theta = 1.81, 1.2
    p = (rho * math.sin(theta), 2 - rho * math.cos(theta))
    expected = 2 * (theta - math.acos(1.8 / rho))
    assert fpl(0.5, [p]) == pytest.approx(expected, abs=1e-9)


def test_obstacle_behind_is_ignored() -> None:
    assert fpl(0.0, [(-1.0, 0.0)]) == pytest.approx(10.0)
    assert fpl(0.5, [(-0.5, 0.0)]) == pytest.approx(10.0)
    # beside the robot, well clear of the outer side: the body turns away from it
    assert fpl(-0.5, [(0.1, 0.5)]) == pytest.approx(10.0)


def test_rear_corner_swing_hits_point_beside_the_rear() -> None:
    # turning left (R = 1) next to a wall point 2 cm right of the rear half: the outer rear corner
    # swings out into it after ψ = θ + acos((R + w)/ρ)
    p = (-0.1, -0.22)
    rho = math.hypot(p[0], 1.0 - p[1])
    theta = math.atan2(p[0], 1.0 - p[1])
    expected = 1.0 * (theta + math.acos(1.2 / rho))
    assert fpl(1.0, [p]) == pytest.approx(expected, abs=1e-9)
    assert 0.0 < expected < 0.3


def test_cap_applies() -> None:
    assert fpl(0.0, [(20.0, 0.0)], cap=4.0) == pytest.approx(4.0)


def test_clearance_straight_measured_from_footprint_both_sides() -> None:
    c = np.array([0.0])
    length = np.array([3.0])
    left = clearances(c, length, np.array([[1.0, 0.5]]), RECT, 1.0)[0]
    right = clearances(c, length, np.array([[1.0, -0.5]]), RECT, 1.0)[0]
    assert left == pytest.approx(0.3)
    assert right == pytest.approx(0.3)  # graph_navigation's |p_y − w| would give 0.7 here
    # beyond the end of the arc (x > length + front): not counted
    assert clearances(c, np.array([0.5]), np.array([[1.0, 0.5]]), RECT, 1.0)[0] == pytest.approx(1.0)


def test_clearance_curved() -> None:
    # R = 2; a point at ρ = 2.6, θ = 0.5 is 0.6 from the centreline, 0.4 from the outer side
    p = np.array([[2.6 * math.sin(0.5), 2 - 2.6 * math.cos(0.5)]])
    assert clearances(np.array([0.5]), np.array([2.0]), p, RECT, 1.0)[0] == pytest.approx(0.4)
    # an arc that ends before reaching the point's angle does not count it
    short = clearances(np.array([0.5]), np.array([0.1]), p, RECT, 1.0)[0]
    assert short == pytest.approx(1.0)


def _brute_force_fpl(c: float, p: np.ndarray, body: Body, cap: float, ds: float = 1e-3) -> float:
    """Slide the rectangle along the arc in steps of ds until it contains the point."""
    for s in np.arange(0.0, cap + ds, ds):
        (ex, ey), a = (v[0] for v in arc_points(np.array([c]), np.array([s])))
        dx, dy = p[0] - ex, p[1] - ey
        bx = math.cos(a) * dx + math.sin(a) * dy
        by = -math.sin(a) * dx + math.cos(a) * dy
        if body.rear <= bx <= body.front and abs(by) <= body.half_width:
            return float(s)
    return cap


@settings(max_examples=150, deadline=None)
@given(
    c=st.floats(-2.5, 2.5).filter(lambda v: abs(v) > 1e-3),
    px=st.floats(-0.3, 3.0),
    py=st.floats(-2.0, 2.0),
)
def test_curved_free_path_matches_brute_force(c: float, px: float, py: float) -> None:
    p = np.array([px, py])
    inside = RECT.rear <= px <= RECT.front and abs(py) <= RECT.half_width
    if inside:
        return  # a point inside the body now is a collision, not a free-path question
    cap = min(3.0, math.pi / abs(c) * 0.5)  # quarter circle, as the planner caps arcs
    analytic = fpl(c, [tuple(p)], RECT, cap)
    brute = _brute_force_fpl(c, p, RECT, cap)
    assert analytic == pytest.approx(brute, abs=5e-3)


def test_rollout_blocks_arcs_that_cannot_stop() -> None:
    curv = np.array([0.0])
    wall = np.array([[1.0, y] for y in np.linspace(-1, 1, 41)])
    r = rollout(curv, wall, RECT, 0.1, np.array([3.0, 0.0]), 4.0, 1.0, stopping_distance=0.1)
    assert r.length[0] == pytest.approx(1.0 - 0.3 - 0.1)
    blocked = rollout(curv, wall, RECT, 0.1, np.array([3.0, 0.0]), 4.0, 1.0, stopping_distance=0.7)
    assert blocked.length[0] == 0.0


def test_rollout_point_inside_footprint_blocks_everything() -> None:
    curv = np.linspace(-1, 1, 5)
    r = rollout(curv, np.array([[0.1, 0.0]]), RECT, 0.1, np.array([3.0, 0.0]), 4.0, 1.0, 0.0)
    assert r.collision_now
    assert np.all(r.length == 0.0)


def test_rollout_margin_band_point_does_not_trap_robot() -> None:
    # a wall point 0.05 m beside the body (inside the 0.1 m margin) must not block driving on
    curv = np.linspace(-1, 1, 5)
    r = rollout(curv, np.array([[0.0, 0.25]]), RECT, 0.1, np.array([3.0, 0.0]), 4.0, 1.0, 0.0)
    assert not r.collision_now
    assert r.length[2] == pytest.approx(3.0)
    assert r.clearance[2] == pytest.approx(0.05)


def test_rollout_cap_at_target() -> None:
    curv = np.array([0.0, 0.5])
    r = rollout(curv, np.zeros((0, 2)), RECT, 0.1, np.array([2.0, 0.0]), 4.0, 1.0, 0.0)
    assert r.length[0] == pytest.approx(2.0)  # straight arc stops at the carrot
    # the left arc (R = 2) stops where it is nearest the carrot: angle atan2(2, 2) = π/4
    assert r.length[1] == pytest.approx(2 * math.pi / 4)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 400), scale=st.sampled_from([0.5, 2.0, 6.0]))
def test_sparse_rollout_kernels_equal_dense_ones(seed: int, n: int, scale: float) -> None:
    """The candidate-pair kernels the rollout uses give exactly (bit for bit) what the dense
    kernels give: free path per arc, and clearance once clamped to max_clearance."""
    from agentd.planner.arcs import (
        _curved_clearance,
        _curved_free_path,
        _Grid,
        _polar,
        _sparse_curved_clearance,
        _sparse_curved_free_path,
    )

    rng = np.random.default_rng(seed)
    c = np.linspace(-2.5, 2.5, 41).astype(np.float32)
    c = c[np.abs(c) >= 1e-5]
    pts = (rng.normal(size=(n, 2)) * scale).astype(np.float32)
    px, py = pts[:, 0], pts[:, 1]
    consider = rng.random(n) < 0.9
    consider[0] = True
    body = RECT.inflate(0.1)
    grid = _Grid.of(c, px, py)
    pol = _polar(c, px, py)
    assert np.array_equal(grid.theta, pol.theta)
    dense = _curved_free_path(_columns(pol, consider), np.ones(int(consider.sum()), bool), body)
    assert np.array_equal(_sparse_curved_free_path(grid, consider, body), dense)
    length = rng.uniform(0.0, 4.0, c.size)
    for max_clear in (0.3, 1.0):
        dense_c = np.clip(_curved_clearance(pol, length, RECT), 0.0, max_clear)
        sparse_c = np.clip(_sparse_curved_clearance(grid, length, RECT, max_clear), 0.0, max_clear)
        assert np.array_equal(sparse_c, dense_c)


def _columns(pol, cols):  # the columns `cols` of a _Polar
    from agentd.planner.arcs import _Polar

    return _Polar(pol.big_r, pol.rho[:, cols], pol.theta[:, cols])
