"""Constant-curvature arc rollouts: free path length and clearance of a rectangular robot.

All geometry is in the robot's **body frame** (x forward, y left, metres). An arc of curvature c
(1/m, positive = left turn) starts at the base link heading along +x; its turning centre is
(0, 1/c). The robot is a rectangle from ``rear`` to ``front`` along x and ±``half_width`` along y,
already inflated by the obstacle margin. Obstacles are points (wall samples and samples of other
robots' outlines).

Free path length (graph_navigation's CheckObstacles, without its quirks):

* straight arc: min over points ahead with |y| ≤ w of (x − front);
* curved arc, radius R = 1/|c|, in the mirrored frame where every turn is a left turn: a point at
  distance ρ from the centre and angle θ (from the start radial) is first touched by the inner side
  (ρ < r2 = hypot(front, R − w)) at angular offset α = acos((R − w)/ρ), or by the front edge at
  α = asin(front/ρ); the arc length to contact is R·(θ − α). Points with ρ outside
  [max(0, R − w), hypot(front, R + w)] are never swept. Points that lie beside the body (θ < α)
  are never hit moving forward and are ignored (graph_navigation blocks the arc on them).
* a point beside or behind the base link can still be hit by the outer rear corner, which swings
  outward on a curve: at radius ρ ∈ (R + w, hypot(rear, R + w)] it is touched after turning by
  θ + acos((R + w)/ρ) (graph_navigation ignores points with x < 0 and misses this); a point inside the
  un-inflated body is a collision now and blocks every arc; a point inside only the margin band
  is judged against the physical (un-inflated) body, so the robot can still drive along or away
  from it but never into it; clearance, measured from the physical footprint, is then below the
  margin.

Clearance is measured from the footprint's side, not from the centreline: for a curved arc the
min over points swept by the arc's angular range of |ρ − R| − w, for a straight arc |y| − w over
points with 0 ≤ x ≤ length + front. Both are clamped to [0, max_clearance].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STRAIGHT_EPS = 1e-5  # |c| below this is a straight arc (1/m)


def sample_curvatures(max_curvature: float, n: int) -> np.ndarray:
    """``n`` curvatures evenly spaced in [−max_curvature, max_curvature] (1/m); n odd includes 0."""
    return np.linspace(-max_curvature, max_curvature, n)


@dataclass(frozen=True, slots=True)
class Body:
    """A rectangular body in the body frame (m): x ∈ [rear, front], y ∈ [−half_width, half_width]."""

    front: float
    rear: float
    half_width: float

    def inflate(self, margin: float) -> Body:
        return Body(self.front + margin, self.rear - margin, self.half_width + margin)


@dataclass(frozen=True, slots=True)
class Rollouts:
    """Per-arc results, each shape (K,)."""

    curvature: np.ndarray
    length: np.ndarray  # usable arc length (m): min(cap, free path); 0 = blocked
    cap: np.ndarray  # the length the arc would have with no obstacle (m)
    free_path: np.ndarray  # obstacle-limited length before the cap (m), ≤ max_free_path
    clearance: np.ndarray  # (m), [0, max_clearance]
    end: np.ndarray  # (K, 2) endpoint after `length` (m)
    end_heading: np.ndarray  # heading change at the endpoint (rad)
    collision_now: bool  # an obstacle point is inside the physical footprint


def arc_points(curvature: np.ndarray, length: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Endpoints (K, 2) and heading changes (K,) of arcs of the given curvature and length."""
    a = curvature * length
    small = np.abs(curvature) < STRAIGHT_EPS
    safe_c = np.where(small, 1.0, curvature)
    x = np.where(small, length, np.sin(a) / safe_c)
    y = np.where(small, 0.0, (1.0 - np.cos(a)) / safe_c)
    return np.column_stack((x, y)), a


@dataclass(frozen=True, slots=True)
class _Polar:
    """Obstacle points about each curved arc's centre, in the mirrored (left-turn) frame, (Kc, n)."""

    big_r: np.ndarray  # (Kc, 1) turning radius (m)
    rho: np.ndarray  # distance from the centre (m)
    theta: np.ndarray  # angle from the start radial (rad), in [0, π] for x ≥ 0


def _polar(curvature: np.ndarray, px: np.ndarray, py: np.ndarray) -> _Polar:
    big_r = 1.0 / np.abs(curvature)[:, None]
    dy = big_r - np.sign(curvature)[:, None] * py[None, :]
    xx = np.broadcast_to(px[None, :], dy.shape)
    return _Polar(big_r, np.hypot(xx, dy), np.arctan2(xx, dy))


def _curved_free_path(pol: _Polar, consider: np.ndarray, body: Body) -> np.ndarray:
    """Free path (m) per curved arc, inf where nothing is hit; ``consider`` masks usable points.

    Two ways a point outside the body is first touched while the body turns about the centre:
    by the leading boundary (inner side or front edge, as in graph_navigation), or — for a point
    just outside the outer side, beside or behind the base link — by the outer rear corner, which
    swings outward on a curve (graph_navigation ignores points behind the base link and so misses it).
    """
    f, w, rr = body.front, body.half_width, body.rear
    big_r, rho, theta = pol.big_r, pol.rho, pol.theta
    r_in = big_r - w
    r_out = big_r + w
    r2 = np.hypot(f, r_in)
    r3 = np.hypot(f, r_out)
    r_rear_out = np.hypot(rr, r_out)
    safe_rho = np.maximum(rho, 1e-12)
    ratio = np.abs(r_in) / safe_rho
    alpha_side = np.arccos(np.minimum(ratio, 1.0))
    alpha_side = np.where(r_in > 0, alpha_side, np.pi - alpha_side)  # π/2 + acos((w−R)/ρ) = π − acos(..)
    alpha_front = np.arcsin(np.minimum(f / safe_rho, 1.0))
    alpha = np.where(rho < r2, alpha_side, alpha_front)
    lead = theta - alpha
    lead_ok = consider[None, :] & (rho >= np.maximum(0.0, r_in)) & (rho <= r3) & (lead >= 0.0)
    dist = np.where(lead_ok, big_r * lead, np.inf)
    # outer rear corner: at radius ρ ∈ (R + w, hypot(rear, R + w)] the body occupies relative angles
    # [−asin(|rear|/ρ), −acos((R + w)/ρ)]; the point enters that arc when ψ = θ + acos((R + w)/ρ)
    ring = consider[None, :] & (rho > r_out) & (rho <= r_rear_out)
    if ring.any():
        gap = np.arccos(np.minimum(r_out / safe_rho, 1.0))
        swing = theta + gap
        swing_ok = ring & (theta < gap) & (swing >= 0.0)
        dist = np.minimum(dist, np.where(swing_ok, big_r * swing, np.inf))
    return dist.min(axis=1)


def _straight_free_path(px: np.ndarray, py: np.ndarray, body: Body) -> float:
    hit = (np.abs(py) <= body.half_width) & (px >= body.front)
    return float(np.min(px[hit] - body.front)) if hit.any() else np.inf


def _curved_clearance(pol: _Polar, length: np.ndarray, body: Body) -> np.ndarray:
    # angular span swept by the body: from the start radial to the end of the arc plus the front
    theta_end = (length[:, None] + body.front) / pol.big_r
    inside = (pol.theta >= 0.0) & (pol.theta <= theta_end)
    return np.where(inside, np.abs(pol.rho - pol.big_r), np.inf).min(axis=1) - body.half_width


def _straight_clearance(px: np.ndarray, py: np.ndarray, length: np.ndarray, body: Body) -> np.ndarray:
    inside = (px[None, :] >= 0.0) & (px[None, :] <= length[:, None] + body.front)
    return np.where(inside, np.abs(py)[None, :], np.inf).min(axis=1) - body.half_width


#: Relative and absolute (m) widening of the squared-distance candidate test below: far more than
#: float32 rounding (~1e-7), so every (arc, point) pair that the exact test accepts is a candidate.
_SLACK = 1e-4


@dataclass(frozen=True, slots=True)
class _Grid:
    """Every (curved arc, obstacle point) pair, in the mirrored (left-turn) frame, float32: what is
    cheap to have for all pairs. ρ (a scalar hypot, the expensive part of :func:`_polar`) is only
    computed for the candidate pairs that can matter (:meth:`candidates`).

    ``big_r`` (Kc, 1) turning radius (m); ``px`` (n,) the points' x (m); ``dy`` (Kc, n) their
    coordinate along the start radial from the centre (m); ``d2`` ≈ ρ² (m², float32 rounding);
    ``theta`` (Kc, n) the angle from the start radial (rad), exactly as in :func:`_polar`."""

    big_r: np.ndarray
    px: np.ndarray
    dy: np.ndarray
    d2: np.ndarray
    theta: np.ndarray

    @classmethod
    def of(cls, curvature: np.ndarray, px: np.ndarray, py: np.ndarray) -> _Grid:
        big_r = 1.0 / np.abs(curvature)[:, None]
        dy = big_r - np.sign(curvature)[:, None] * py[None, :]
        d2 = dy * dy
        d2 += px * px
        return cls(big_r, px, dy, d2, np.arctan2(px, dy))

    def candidates(
        self, lo: np.ndarray, hi: np.ndarray, also: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The pairs whose ρ may lie in [lo, hi] (Kc, 1) m (a superset, from ``d2``), and where
        ``also`` (Kc, n) bool when given: (row index, ρ, θ, dy) per candidate pair, rows ascending."""
        lo2 = np.square(np.maximum(lo * (1.0 - _SLACK) - _SLACK, 0.0))
        hi2 = np.square(hi * (1.0 + _SLACK) + _SLACK)
        ok = (self.d2 >= lo2) & (self.d2 <= hi2)
        if also is not None:
            ok &= also
        idx = np.flatnonzero(ok)
        rows, cols = np.divmod(idx, self.px.size)
        x = self.px[cols]
        y = self.dy.ravel()[idx]
        return rows, np.hypot(x, y), self.theta.ravel()[idx], y


def _row_min(rows: np.ndarray, values: np.ndarray, n_rows: int) -> np.ndarray:
    """Per-row minimum (n_rows,) of ``values`` grouped by ``rows``; inf for a row with none."""
    out = np.full(n_rows, np.inf, dtype=values.dtype)
    np.minimum.at(out, rows, values)
    return out


def _sparse_curved_free_path(grid: _Grid, consider: np.ndarray, body: Body) -> np.ndarray:
    """:func:`_curved_free_path` of the points ``consider`` (n,) bool, evaluated only for the pairs
    whose ρ may lie in the swept annulus, element for element with the same float32 operations:
    the result is identical. Free path (m) per curved arc, inf where nothing is hit."""
    f, w, rr = body.front, body.half_width, body.rear
    big_r = grid.big_r
    r_in = big_r - w
    r_out = big_r + w
    r2 = np.hypot(f, r_in)
    r3 = np.hypot(f, r_out)
    r_rear_out = np.hypot(rr, r_out)
    lo = np.maximum(0.0, r_in)
    rows, rho, theta, _ = grid.candidates(lo, np.maximum(r3, r_rear_out), consider[None, :])
    big_r, r_in, r_out = big_r.ravel()[rows], r_in.ravel()[rows], r_out.ravel()[rows]
    safe_rho = np.maximum(rho, 1e-12)
    ratio = np.abs(r_in) / safe_rho
    alpha_side = np.arccos(np.minimum(ratio, 1.0))
    alpha_side = np.where(r_in > 0, alpha_side, np.pi - alpha_side)
    alpha_front = np.arcsin(np.minimum(f / safe_rho, 1.0))
    alpha = np.where(rho < r2.ravel()[rows], alpha_side, alpha_front)
    lead = theta - alpha
    lead_ok = (rho >= lo.ravel()[rows]) & (rho <= r3.ravel()[rows]) & (lead >= 0.0)
    dist = np.where(lead_ok, big_r * lead, np.inf)
    ring = (rho > r_out) & (rho <= r_rear_out.ravel()[rows])
    if ring.any():
        gap = np.arccos(np.minimum(r_out / safe_rho, 1.0))
        swing = theta + gap
        swing_ok = ring & (theta < gap) & (swing >= 0.0)
        dist = np.minimum(dist, np.where(swing_ok, big_r * swing, np.inf))
    return _row_min(rows, dist, grid.big_r.shape[0])


def _sparse_curved_clearance(grid: _Grid, length: np.ndarray, body: Body, max_clearance: float) -> np.ndarray:
    """:func:`_curved_clearance`, evaluated only where it can matter once clamped to
    ``max_clearance``: the pairs inside the swept angular range whose ρ may lie within
    ``half_width + max_clearance`` of the arc's circle. Identical to the dense version after the
    clamp to [0, max_clearance] (a farther pair's clearance would be clamped to it anyway)."""
    big_r = grid.big_r
    w = body.half_width
    theta_end = (length[:, None] + body.front) / big_r
    inside = (grid.theta >= 0.0) & (grid.theta <= theta_end)
    reach = w + max_clearance
    rows, rho, _, _ = grid.candidates(big_r - reach, big_r + reach, inside)
    return _row_min(rows, np.abs(rho - big_r.ravel()[rows]), big_r.shape[0]) - w


def free_path_lengths(curvature: np.ndarray, pts: np.ndarray, body: Body, max_len: float) -> np.ndarray:
    """Free path length (m) of each arc (K,) against obstacle points (n, 2), capped at ``max_len``.

    ``body`` is the inflated body. Points inside it must already be removed (see module docs).
    """
    out = np.full(curvature.size, float(max_len))
    if pts.size == 0:
        return out
    px, py = pts[:, 0], pts[:, 1]
    consider = px >= body.rear
    straight = np.abs(curvature) < STRAIGHT_EPS
    if straight.any():
        out[straight] = min(max_len, _straight_free_path(px[consider], py[consider], body))
    if (~straight).any():
        pol = _polar(curvature[~straight], px, py)
        out[~straight] = np.minimum(max_len, _curved_free_path(pol, consider, body))
    return out


def clearances(
    curvature: np.ndarray, length: np.ndarray, pts: np.ndarray, body: Body, max_clearance: float
) -> np.ndarray:
    """Clearance (m) of each arc from the footprint's sides to the nearest point it passes, (K,)."""
    out = np.full(curvature.size, float(max_clearance))
    if pts.size == 0:
        return out
    px, py = pts[:, 0], pts[:, 1]
    straight = np.abs(curvature) < STRAIGHT_EPS
    if straight.any():
        out[straight] = _straight_clearance(px, py, length[straight], body)
    if (~straight).any():
        pol = _polar(curvature[~straight], px, py)
        out[~straight] = _curved_clearance(pol, length[~straight], body)
    return np.clip(out, 0.0, max_clearance)


def _outside_mask(pts: np.ndarray, body: Body, margin: float) -> np.ndarray:
    infl = body.inflate(margin)
    px, py = pts[:, 0], np.abs(pts[:, 1])
    return ~((px > infl.rear) & (px < infl.front) & (py < infl.half_width))


def split_inside(pts: np.ndarray, body: Body, margin: float) -> tuple[np.ndarray, bool, bool]:
    """Remove points inside the inflated body; report (kept points, any inside the margin band,
    any inside the physical footprint)."""
    if pts.size == 0:
        return pts, False, False
    px = pts[:, 0]
    py = np.abs(pts[:, 1])
    infl = body.inflate(margin)
    in_infl = (px > infl.rear) & (px < infl.front) & (py < infl.half_width)
    if not in_infl.any():
        return pts, False, False
    in_phys = (px > body.rear) & (px < body.front) & (py < body.half_width)
    return pts[~in_infl], True, bool(in_phys.any())


def rollout(
    curvature: np.ndarray,
    pts: np.ndarray,
    body: Body,
    margin: float,
    target: np.ndarray,
    max_free_path: float,
    max_clearance: float,
    stopping_distance: float,
    predicted: np.ndarray | None = None,
) -> Rollouts:
    """Score-ready rollouts of every arc against obstacle points (body frame).

    ``pts`` are obstacles now (walls, other robots' current outlines); ``predicted`` are where other
    robots are predicted to be (they cut arcs but never count as a collision now).

    Each arc is first capped at the point nearest the ``target`` (the carrot, body frame), at a
    quarter circle and at ``max_free_path``, but never below the ``stopping_distance``; then cut at
    the free path. An arc whose free path is shorter than the stopping distance is blocked (length 0).
    """
    _, _in_band, in_body = split_inside(pts, body, margin)
    if predicted is not None and predicted.size:
        # where other robots are predicted to be: obstacles ahead, but never a collision now (a
        # robot behind us, predicted to move into our place, must not freeze us)
        pts = np.concatenate((pts.reshape(-1, 2), predicted[_outside_mask(predicted, body, margin)]))
    # the hot path runs in float32 (body-frame coordinates are within metres of the robot, so the
    # error is ~1e-6 m) because numpy's float32 transcendental kernels are ~4x faster
    curvature_in = curvature
    curvature = curvature.astype(np.float32)
    pts = pts.astype(np.float32)
    # points behind the (inflated) rear edge can never be hit by a forward arc
    pts = pts[pts[:, 0] >= body.rear - margin] if pts.size else pts
    keep_mask = _outside_mask(pts, body, margin) if pts.size else np.zeros(0, dtype=bool)
    kept = pts[keep_mask]
    infl = body.inflate(margin)
    straight = np.abs(curvature) < STRAIGHT_EPS
    curved = ~straight
    fpl = np.full(curvature.size, float(max_free_path))
    clear = np.full(curvature.size, float(max_clearance))
    px, py = pts[:, 0], pts[:, 1]  # all points, for clearance (from the physical body)
    kx, ky = kept[:, 0], kept[:, 1]  # points outside the inflated body, for free path
    grid = _Grid.of(curvature[curved], px, py) if curved.any() and pts.size else None
    if pts.size and straight.any():
        fpl[straight] = min(max_free_path, _straight_free_path(kx, ky, infl))
    if grid is not None and kept.size:
        fpl[curved] = np.minimum(max_free_path, _sparse_curved_free_path(grid, keep_mask, infl))
    band = ~keep_mask
    if pts.size and band.any():
        # points inside the margin band (but outside the body) are judged against the physical
        # body: the margin is soft, contact is not; the robot can still drive along or away
        bx, by = px[band], py[band]
        if straight.any():
            fpl[straight] = np.minimum(fpl[straight], _straight_free_path(bx, by, body))
        if grid is not None:
            bsub = _polar(curvature[curved], bx, by)
            fpl[curved] = np.minimum(
                fpl[curved], _curved_free_path(bsub, np.ones(int(band.sum()), bool), body)
            )

    # target-limited cap (graph_navigation's SetMaxPathLength)
    safe_c = np.where(straight, 1.0, curvature)
    big_r = 1.0 / np.abs(safe_c)
    # angle of the arc point nearest the target, about the centre from the start radial (mirrored
    # so that every arc turns left)
    ty = np.sign(safe_c) * target[1]
    phi_t = np.arctan2(target[0], big_r - ty)
    phi_t = np.where(phi_t < 0, phi_t + 2 * np.pi, phi_t)
    cap = np.where(
        straight,
        max(float(target[0]), 0.0),
        np.minimum(np.minimum(phi_t, np.pi / 2) * big_r, max_free_path),
    )
    cap = np.minimum(np.maximum(cap, stopping_distance), max_free_path)
    length = np.minimum(cap, fpl)
    length = np.where(fpl < stopping_distance, 0.0, length)
    if in_body:
        length = np.zeros_like(length)
    if pts.size:
        if straight.any():
            clear[straight] = _straight_clearance(px, py, length[straight], body)
        if grid is not None:
            clear[curved] = _sparse_curved_clearance(grid, length[curved], body, max_clearance)
        clear = np.clip(clear, 0.0, max_clearance)
    length = length.astype(np.float64)
    end, heading = arc_points(curvature_in, length)
    return Rollouts(
        curvature_in,
        length,
        cap.astype(np.float64),
        fpl.astype(np.float64),
        clear.astype(np.float64),
        end,
        heading,
        in_body,
    )
