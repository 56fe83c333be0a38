"""Obstacle points for the local planner: walls sampled once per map, other robots per cycle.

Walls (map frame) are sampled every ``spacing`` metres once, when the world is built, and indexed
with a k-d tree so each cycle only the points in a local window around the robot are used (a large
floor such as GDC3 has 6444 wall segments). Other robots are their footprint outlines, at their
observed pose and, when they move, propagated at their observed velocity over a short horizon.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial import cKDTree

from agentd.core.geometry import rectangle_outline, sample_segments
from agentd.core.types import Footprint, RobotState


@dataclass(frozen=True)
class WallCloud:
    """Wall sample points (n, 2) in the map frame and their k-d tree."""

    points: np.ndarray
    tree: cKDTree | None

    @classmethod
    def from_segments(cls, walls: np.ndarray, spacing: float = 0.05) -> WallCloud:
        pts = sample_segments(np.asarray(walls, dtype=float).reshape(-1, 4), spacing)
        pts = np.unique(np.round(pts, 6), axis=0) if len(pts) else pts
        return cls(pts, cKDTree(pts) if len(pts) else None)

    def near(self, x: float, y: float, radius: float) -> np.ndarray:
        """Wall points within ``radius`` (m) of (x, y), shape (k, 2)."""
        if self.tree is None:
            return np.zeros((0, 2))
        idx = self.tree.query_ball_point((x, y), radius)
        return self.points[np.sort(np.asarray(idx, dtype=int))]


@lru_cache(maxsize=64)
def _outline(length: float, width: float, offset: float, spacing: float) -> np.ndarray:
    pts = rectangle_outline(length, width, offset, spacing)
    pts.setflags(write=False)
    return pts


def outline_points(fp: Footprint, spacing: float) -> np.ndarray:
    """Body-frame outline samples of a footprint (read-only array, memoized by shape)."""
    return _outline(fp.length, fp.width, fp.base_link_offset, spacing)


def robots_points(
    others: list[RobotState],
    spacing: float,
    horizon: float,
    steps: int = 2,
    min_speed: float = 0.05,
    inflate: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Outline points of many robots (map frame): (where they are now, where they are predicted to
    be), vectorized per footprint shape, each footprint grown by ``inflate`` metres on every side
    (a social margin: robots keep more room from robots than from walls). A robot that moves
    faster than ``min_speed`` (m/s) and is not stale is also placed at ``steps`` times up to
    ``horizon`` seconds ahead along its observed velocity (constant velocity and yaw rate)."""
    now: dict[Footprint, list[tuple[float, float, float]]] = {}
    ahead: dict[Footprint, list[tuple[float, float, float]]] = {}
    for other in others:
        p = other.pose
        now.setdefault(other.footprint, []).append((p.x, p.y, p.theta))
        if not other.stale and horizon > 0 and other.twist.speed > min_speed:
            vel = other.world_velocity()
            poses = ahead.setdefault(other.footprint, [])
            for k in range(1, steps + 1):
                tau = horizon * k / steps
                poses.append((p.x + vel[0] * tau, p.y + vel[1] * tau, p.theta + other.twist.omega * tau))
    return _place(now, spacing, inflate), _place(ahead, spacing, inflate)


def _place(
    groups: dict[Footprint, list[tuple[float, float, float]]], spacing: float, inflate: float
) -> np.ndarray:
    out = []
    for fp, plist in groups.items():
        grown = Footprint(fp.length + 2 * inflate, fp.width + 2 * inflate, fp.base_link_offset)
        body = outline_points(grown, max(spacing, 0.1))
        arr = np.asarray(plist)
        c = np.cos(arr[:, 2])[:, None]
        s = np.sin(arr[:, 2])[:, None]
        x = arr[:, 0:1] + c * body[None, :, 0] - s * body[None, :, 1]
        y = arr[:, 1:2] + s * body[None, :, 0] + c * body[None, :, 1]
        out.append(np.column_stack((x.ravel(), y.ravel())))
    return np.concatenate(out) if out else np.zeros((0, 2))
