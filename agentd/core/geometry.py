"""Small, vectorized planar geometry helpers (map frame unless stated otherwise)."""

from __future__ import annotations

import math

import numpy as np

from agentd.core.types import Pose


def advance_pose(
    x: float, y: float, th: float, vx: float, vy: float, w: float, dt: float
) -> tuple[float, float, float]:
    """Pose (x, y, θ) moved for ``dt`` s at the body twist (vx, vy, ω) (midpoint heading)."""
    thm = th + 0.5 * w * dt
    c, s = math.cos(thm), math.sin(thm)
    return x + (c * vx - s * vy) * dt, y + (s * vx + c * vy) * dt, th + w * dt


def wrap_angle(a: float) -> float:
    """Wrap an angle (rad) to (−π, π]."""
    return math.atan2(math.sin(a), math.cos(a))


def compose(a: Pose, b: Pose) -> Pose:
    """``a ∘ b``: pose ``b``, given in the frame of pose ``a``, expressed in ``a``'s parent frame
    (e.g. odometry composed with the start pose gives the map pose); θ wrapped to (−π, π]."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    return Pose(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, wrap_angle(a.theta + b.theta))


def relative(a: Pose, b: Pose) -> Pose:
    """``a⁻¹ ∘ b``: pose ``b`` expressed in the frame of pose ``a`` (θ not wrapped)."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    dx, dy = b.x - a.x, b.y - a.y
    return Pose(c * dx + s * dy, -s * dx + c * dy, b.theta - a.theta)


def to_body(points: np.ndarray, x: float, y: float, theta: float) -> np.ndarray:
    """Map-frame points (n, 2) → body frame of a robot at pose (x, y, θ)."""
    c, s = math.cos(theta), math.sin(theta)
    dx = points[:, 0] - x
    dy = points[:, 1] - y
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy))


def to_map(points: np.ndarray, x: float, y: float, theta: float) -> np.ndarray:
    """Body-frame points (n, 2) of a robot at pose (x, y, θ) → map frame."""
    c, s = math.cos(theta), math.sin(theta)
    px = points[:, 0]
    py = points[:, 1]
    return np.column_stack((x + c * px - s * py, y + s * px + c * py))


def sample_segments(segments: np.ndarray, spacing: float) -> np.ndarray:
    """Points every ``spacing`` metres (or closer) along segments (M, 4), endpoints included, (n, 2)."""
    if len(segments) == 0:
        return np.zeros((0, 2))
    p0 = segments[:, 0:2]
    p1 = segments[:, 2:4]
    length = np.hypot(*(p1 - p0).T)
    counts = np.maximum(1, np.ceil(length / spacing).astype(int))
    seg_idx = np.repeat(np.arange(len(segments)), counts + 1)
    starts = np.concatenate(([0], np.cumsum(counts + 1)[:-1]))
    local = np.arange(seg_idx.size) - np.repeat(starts, counts + 1)
    t = local / np.repeat(counts, counts + 1)
    return p0[seg_idx] + (p1 - p0)[seg_idx] * t[:, None]


def rectangle_outline(length: float, width: float, offset: float, spacing: float) -> np.ndarray:
    """Points along the outline of a body-frame rectangle centred ``offset`` ahead of the origin, (n, 2)."""
    f, r, w = length / 2 + offset, -length / 2 + offset, width / 2
    corners = np.array([[f, w], [r, w], [r, -w], [f, -w], [f, w]])
    segs = np.column_stack((corners[:-1], corners[1:]))
    pts = sample_segments(segs, spacing)
    return np.unique(np.round(pts, 9), axis=0)


def boxes_near(boxes: np.ndarray, xy: np.ndarray, reach: float) -> np.ndarray:
    """(Z,) bool: the axis-aligned boxes (Z, 4) (xmin, ymin, xmax, ymax) with at least one of the
    points ``xy`` (k, 2) within ``reach`` m of them (same frame)."""
    x = xy[:, 0][None, :]
    y = xy[:, 1][None, :]
    dx = np.maximum(np.maximum(boxes[:, 0:1] - x, 0.0), x - boxes[:, 2:3])
    dy = np.maximum(np.maximum(boxes[:, 1:2] - y, 0.0), y - boxes[:, 3:4])
    return (dx * dx + dy * dy <= reach * reach).any(axis=1)
