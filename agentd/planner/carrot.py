"""Pure-pursuit carrot on the global path (map frame, metres).

The carrot is the point where the circle of radius ``carrot_dist`` around the robot leaves the
path, searched forward from the path segment closest to the robot. The search starts no earlier
than ``from_segment`` (the progress remembered from the last cycle), so a path that doubles back
near itself never pulls the carrot backwards.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np


def closest_segment(path: np.ndarray, p: np.ndarray, from_segment: int = 0) -> tuple[int, np.ndarray, float]:
    """Index of the path segment nearest ``p`` (at or after ``from_segment``), the nearest point on it,
    and the distance to it (m). A one-point path is a single degenerate segment."""
    if len(path) == 1:
        return 0, path[0].copy(), float(np.hypot(*(path[0] - p)))
    a = path[from_segment:-1]
    d = path[from_segment + 1 :] - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / dd, 0.0, 1.0)
    q = a + t[:, None] * d
    dist = np.hypot(*(q - p).T)
    k = int(np.argmin(dist))
    return from_segment + k, q[k], float(dist[k])


def carrot(
    path: np.ndarray, p: np.ndarray, carrot_dist: float, from_segment: int = 0
) -> tuple[np.ndarray, int]:
    """The carrot (2,) in the map frame and the index of the closest segment (the new progress).

    * If the goal (last path point) is within ``carrot_dist``: the goal.
    * If the robot is farther than ``carrot_dist`` from the path: its projection onto the path.
    * Otherwise the circle–path intersection on the first segment that leaves the circle.
    """
    seg, proj, dist = closest_segment(path, p, from_segment)
    goal = path[-1]
    if math.hypot(goal[0] - p[0], goal[1] - p[1]) <= carrot_dist:
        return goal.copy(), seg
    if dist >= carrot_dist:
        return proj, seg
    verts = path[seg + 1 :]
    outside = np.hypot(*(verts - p).T) > carrot_dist
    if not outside.any():
        return goal.copy(), seg
    k = seg + 1 + int(np.argmax(outside))  # first vertex outside the circle
    a = path[k - 1] if k - 1 > seg else proj
    b = path[k]
    d = b - a
    f = a - p
    qa = float(d @ d)
    qb = 2.0 * float(f @ d)
    qc = float(f @ f) - carrot_dist**2
    disc = max(qb * qb - 4 * qa * qc, 0.0)
    t = (-qb + math.sqrt(disc)) / (2 * qa) if qa > 1e-18 else 1.0
    return a + min(max(t, 0.0), 1.0) * d, seg


def segment_clear(a: np.ndarray, b: np.ndarray, pts: np.ndarray, half_width: float) -> bool:
    """True if no point lies within ``half_width`` of the segment a–b."""
    if pts.size == 0:
        return True
    d = b - a
    dd = float(d @ d)
    if dd < 1e-18:
        return bool(np.min(np.hypot(*(pts - a).T)) >= half_width)
    t = np.clip((pts - a) @ d / dd, 0.0, 1.0)
    q = a + t[:, None] * d
    return bool(np.min(np.hypot(*(pts - q).T)) >= half_width)


def visible_carrot(
    path: np.ndarray,
    p: np.ndarray,
    target: np.ndarray,
    from_segment: int,
    walls: np.ndarray,
    half_width: float,
    step: float = 0.1,
) -> np.ndarray:
    """The carrot pulled back along the path until the corridor of ``half_width`` from ``p`` to it is
    free of wall points (map frame): pure pursuit must not cut a corner into a door jamb.

    A carrot beyond a corner is seen past the corner's wall; aiming at it swings the robot into the
    wall (a wide robot rounds a jamb and ends up crosswise in the doorway). Candidates are path
    points every ``step`` m from the robot's projection on the path until the path first leaves the
    circle through ``target`` (where :func:`carrot` put it); the farthest one with a free corridor is
    chosen. If none is free (the robot is already beside a wall), ``target`` is returned unchanged."""
    if walls.size == 0 or segment_clear(p, target, walls, half_width):
        return target
    seg, proj, _ = closest_segment(path, p, from_segment)
    verts = np.vstack((proj[None, :], path[seg + 1 :]))
    reach = float(np.hypot(*(target - p))) + 1e-9
    cands: list[np.ndarray] = []
    for a, b in itertools.pairwise(verts):
        n = max(math.ceil(float(np.hypot(*(b - a))) / step), 1)
        for q in a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a):
            if float(np.hypot(*(q - p))) > reach:
                break
            cands.append(q)
        else:
            continue
        break
    for q in reversed(cands):
        if segment_clear(p, q, walls, half_width):
            return q
    return target


def shortcut_start(
    path: np.ndarray,
    walls_near: Callable[[np.ndarray, float], np.ndarray],
    half_width: float,
    max_len: float = 3.0,
) -> np.ndarray:
    """The path with its first vertices dropped where the robot can drive straight past them.

    A global plan starts at the robot, runs to the nearest graph edge and along the graph. Where
    that edge's nearest point is a node beside or behind the robot, the plan doubles back on
    itself; the carrot then jumps between the leg back and the leg on, and the robot turns back
    and forth on the spot. The start is joined instead to the farthest vertex such that the
    vertices skipped lie within ``max_len`` m of path length from the start and the straight
    corridor of ``half_width`` (m) to it is free of walls. A vertex within ``max_len`` m of the
    start in a straight line may be joined too, however long the plan to it: a robot replanning
    just past its goal gets a plan back to the nearest graph node, which may be a door several
    metres behind it, and on to the goal; it would drive back to that door (and queue there).
    ``walls_near(centre, radius)`` returns the wall points (map frame) within ``radius`` m of
    ``centre``. Returns ``path`` unchanged when no vertex can be skipped."""
    if len(path) < 3:
        return path
    along = np.cumsum(np.hypot(*np.diff(path, axis=0).T))
    straight = np.hypot(*(path - path[0]).T)
    best = 1
    for k in range(2, len(path)):
        if along[k - 2] > max_len and straight[k] > max_len:
            continue
        a, b = path[0], path[k]
        reach = 0.5 * float(np.hypot(*(b - a))) + half_width
        if segment_clear(a, b, walls_near(0.5 * (a + b), reach), half_width):
            best = k
    if best == 1:
        return path
    return np.vstack((path[:1], path[best:]))


def lineup_carrot(
    path: np.ndarray,
    p: np.ndarray,
    from_segment: int,
    walls_near: Callable[[np.ndarray, float], np.ndarray],
    half_width: float,
    lookahead: float,
    horizon: float,
) -> np.ndarray | None:
    """The carrot on the axis of the next tight path segment, for a robot that cannot turn in place.

    A segment is *tight* where its corridor of ``half_width`` (m) holds a wall point: a gap the
    robot passes with little room to spare. A car must enter it lined up with the segment; pure
    pursuit toward a carrot beyond the segment's start cuts the corner and brings the car to the
    jamb at an angle, where it can neither go on nor turn (doorway-lab: a 0.40 m wide car, a 0.5 m
    gap, a 0.6 m turning radius). So while the tight segment a–b starts within ``horizon`` m of
    path length from the robot and the robot's projection onto its line has not passed b, the
    carrot is the point ``lookahead`` m beyond that projection on the line (extended back before
    a), or that far along the path where this passes b: the car tracks the axis, converging onto
    it before the gap. ``walls_near`` as in :func:`shortcut_start`. Returns None when no tight
    segment is near (use the plain carrot)."""
    seg, proj, _ = closest_segment(path, p, from_segment)
    run = 0.0
    start = proj
    for k in range(seg, len(path) - 1):
        a, b = path[k], path[k + 1]
        if k > seg:
            run += float(np.hypot(*(a - start)))
            start = a
        if run > horizon:
            return None
        length = float(np.hypot(*(b - a)))
        if length < 1e-9:
            continue
        walls = walls_near(0.5 * (a + b), 0.5 * length + half_width)
        if segment_clear(a, b, walls, half_width):
            continue
        u = (b - a) / length
        s = float((p - a) @ u)
        if s >= length:
            return None
        if s + lookahead <= length:
            return a + (s + lookahead) * u
        return point_along(path[k + 1 :], s + lookahead - length)
    return None


def point_along(path: np.ndarray, dist: float) -> np.ndarray:
    """The point ``dist`` m along ``path`` from its first vertex (its last vertex if shorter)."""
    for a, b in itertools.pairwise(path):
        d = float(np.hypot(*(b - a)))
        if dist <= d:
            return a + (dist / max(d, 1e-18)) * (b - a)
        dist -= d
    return path[-1].copy()
