"""Conflict detection from observations only: who is in each conflict set C_φ.

A robot (self included) belongs to the conflict set of zone φ when, judged from its observed
**pose and heading** (never its speed, so a robot waiting at v = 0 stays in):

* its base link is inside the zone polygon, or
* it is outside, within ``detect_dist`` metres of the zone, and heading toward it: the angle
  between its heading and the direction to the nearest point of the zone is at most
  ``heading_tol``.

A robot that leaves the zone heading away is out, so everyone behind it moves up. The rule uses
nothing private: every robot evaluates it on the same observed states, so they agree on C.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from agentd.core.types import RobotState


@dataclass(frozen=True, slots=True)
class Fleet:
    """Observed states of the robots a robot reasons about, as arrays (map frame, SI units)."""

    ids: tuple[str, ...]
    xy: np.ndarray  # (m, 2)
    heading: np.ndarray  # (m,)
    speed: np.ndarray  # (m,) forward speed, m/s
    max_speed: np.ndarray  # (m,)
    length: np.ndarray  # (m,) footprint length, m

    @classmethod
    def of(cls, states: list[RobotState]) -> Fleet:
        return cls(
            tuple(s.robot_id for s in states),
            np.array([(s.pose.x, s.pose.y) for s in states], dtype=float).reshape(-1, 2),
            np.array([s.pose.theta for s in states], dtype=float),
            np.array([max(s.twist.vx, 0.0) for s in states], dtype=float),
            np.array([s.max_speed for s in states], dtype=float),
            np.array([s.footprint.length for s in states], dtype=float),
        )


@dataclass(frozen=True, slots=True)
class ZoneView:
    """Per-robot geometry relative to one zone: inside flags, distance to the zone (0 inside),
    and membership."""

    inside: np.ndarray  # (m,) bool
    distance: np.ndarray  # (m,) m, 0 when inside
    member: np.ndarray  # (m,) bool


@lru_cache(maxsize=1024)
def _edges(zone) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Polygon edges of a zone, computed once: starts a (P, 2), vectors e (P, 2), |e|² (P,)."""
    a = np.asarray(zone.polygon, dtype=float)
    e = np.roll(a, -1, axis=0) - a
    return a, e, np.maximum(np.einsum("pk,pk->p", e, e), 1e-18)


def _inside_and_nearest(zone, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point-in-polygon (boundary inclusive), nearest boundary point and distance, for (m, 2) points."""
    a, e, len2 = _edges(zone)
    rel = xy[:, None, :] - a[None, :, :]  # (m, P, 2)
    t = np.clip((rel[..., 0] * e[:, 0] + rel[..., 1] * e[:, 1]) / len2, 0.0, 1.0)
    qx = a[:, 0] + t * e[:, 0]
    qy = a[:, 1] + t * e[:, 1]
    d = np.hypot(qx - xy[:, 0:1], qy - xy[:, 1:2])
    k = np.argmin(d, axis=1)
    rows = np.arange(len(xy))
    # even-odd rule on a horizontal ray
    ay = a[:, 1]
    by = ay + e[:, 1]
    py = xy[:, 1:2]
    straddle = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[:, 0] + (py - ay) * e[:, 0] / e[:, 1]
    inside = (np.count_nonzero(straddle & (xy[:, 0:1] < x_cross), axis=1) % 2 == 1) | (d[rows, k] <= 1e-9)
    return inside, np.column_stack((qx[rows, k], qy[rows, k])), d[rows, k]


def zone_view(zone, fleet: Fleet, detect_dist: float, heading_tol: float) -> ZoneView:
    """Membership of every robot of ``fleet`` in the conflict set of ``zone`` (a ConflictZone)."""
    if len(fleet.ids) == 0:
        empty = np.zeros(0, dtype=bool)
        return ZoneView(empty, np.zeros(0), empty)
    inside, near, dist = _inside_and_nearest(zone, fleet.xy)
    dist = np.where(inside, 0.0, dist)
    to_zone = np.arctan2(near[:, 1] - fleet.xy[:, 1], near[:, 0] - fleet.xy[:, 0])
    off = np.abs(np.arctan2(np.sin(to_zone - fleet.heading), np.cos(to_zone - fleet.heading)))
    approaching = (~inside) & (dist <= detect_dist) & (off <= heading_tol)
    return ZoneView(inside, dist, inside | approaching)


def progress_to_point(fleet: Fleet, point: np.ndarray) -> np.ndarray:
    """Signed distance (m) to ``point``: the Euclidean distance, negative when the point lies behind
    the robot (it has passed it). Independent of small heading changes, unlike a projection."""
    dx = point[0] - fleet.xy[:, 0]
    dy = point[1] - fleet.xy[:, 1]
    ahead = dx * np.cos(fleet.heading) + dy * np.sin(fleet.heading) >= 0.0
    d = np.hypot(dx, dy)
    return np.where(ahead, d, -d)
