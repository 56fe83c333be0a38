"""Conflict zones, and deriving them for maps that have none (DESIGN.md §3).

A :class:`ConflictZone` is a polygon in the map frame (metres). :func:`derive_zones` finds

(a) **junctions**: a rectangle around every navigation-graph node of degree ≥ 3. It starts as a
    square whose side is the local corridor free width (per incident edge the narrowest width measured
    across it at :data:`JUNCTION_PROBE` m from the node; the median over the incident edges; clamped
    to [:data:`JUNCTION_MIN_SIDE`, :data:`JUNCTION_MAX_SIDE`] m), with its axes along the nearby walls
    (or the incident edges where no wall is near); each half-axis is then shrunk to the walls (the
    median distance of a fan of five parallel rays), so the zone does not reach behind a wall;
(b) **narrow passages**: wherever the free width across a graph edge is below twice
    (``robot_width`` + 2·``margin``). The free width is measured at samples every
    :data:`SAMPLE_STEP` m along each edge by casting rays perpendicular to the edge both ways against
    the walls (capped at :data:`MAX_WIDTH` m). Each stretch of narrow samples becomes a rectangle along
    the edge spanning the measured walls, extended :data:`PASSAGE_EXTENSION` m at both ends (never past
    a dead-end node of degree 1); stretches whose extended rectangles overlap merge. A narrow stretch
    at a dead end whose width opens up steadily (a node tucked into a room corner) is not a passage.

Every derived polygon is clipped to the map bounds. Names are deterministic: ``junction-<node>`` and
``passage-<edge>-<k>`` (k counts the passages along one edge from its first node).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agentd.world.mapdata import MapData

JUNCTION = "junction"
PASSAGE = "passage"

SAMPLE_STEP = 0.25  # m between free-width samples along an edge
MAX_WIDTH = 10.0  # m: free widths are capped here (also the ray range)
PASSAGE_EXTENSION = 1.0  # m added at both ends of a narrow stretch
WEDGE_PROBE = 0.5  # m from a dead-end node where the width is compared with the width at the node
WEDGE_SLOPE = 1.0  # m of width per m: faster opening away from a dead end = a room corner, not a passage
JUNCTION_MIN_SIDE = 1.0  # m
JUNCTION_MAX_SIDE = 6.0  # m
JUNCTION_PROBE = (0.5, 1.0, 1.5, 2.0)  # m along each incident edge: where its corridor width is probed
_RAY_CHUNK_ELEMENTS = 2_000_000  # rays × segments evaluated at once (memory bound)
_RAY_CHUNK = 256  # rays per chunk, so that culling walls by the chunk's bounding box pays off


def _polygon_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@dataclass(frozen=True, eq=False)
class ConflictZone:
    """A named conflict zone: a simple polygon ``(P, 2)`` (m, map frame), P ≥ 3, and its ``kind``
    (``"junction"``, ``"passage"``, or whatever a scenario file says). Immutable; equal when name, kind
    and vertices are equal."""

    name: str
    polygon: np.ndarray
    kind: str

    def __post_init__(self) -> None:
        poly = np.array(self.polygon, dtype=np.float64, copy=True).reshape(-1, 2)
        if len(poly) < 3 or not np.all(np.isfinite(poly)):
            raise ValueError(
                f"zone {self.name!r}: polygon needs ≥ 3 finite (x, y) vertices, got {poly.tolist()}"
            )
        poly.setflags(write=False)
        object.__setattr__(self, "polygon", poly)
        # derived once (the zone is immutable): what the priority layer asks for every cycle
        centroid = self._area_centroid(poly)
        centroid.setflags(write=False)
        object.__setattr__(self, "_centroid", centroid)
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        object.__setattr__(self, "_bbox", (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])))
        object.__setattr__(self, "_hash", hash((self.name, self.kind, poly.tobytes())))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ConflictZone):
            return NotImplemented
        return (
            self.name == other.name
            and self.kind == other.kind
            and self.polygon.shape == other.polygon.shape
            and bool(np.array_equal(self.polygon, other.polygon))
        )

    def __hash__(self) -> int:
        return self._hash

    @property
    def area(self) -> float:
        """Unsigned polygon area (m²)."""
        return abs(_polygon_area(self.polygon))

    @property
    def centroid(self) -> np.ndarray:
        """Area centroid ``(2,)`` (m, map frame, read-only); the vertex mean for a degenerate polygon."""
        return self._centroid

    @staticmethod
    def _area_centroid(poly: np.ndarray) -> np.ndarray:
        a = _polygon_area(poly)
        if abs(a) < 1e-12:
            return poly.mean(axis=0)
        x, y = poly[:, 0], poly[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        return np.array([np.sum((x + xn) * cross), np.sum((y + yn) * cross)]) / (6.0 * a)

    def bbox(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the polygon (m)."""
        return self._bbox

    def contains_many(self, xy: Any) -> np.ndarray:
        """Vectorized point-in-polygon for ``(K, 2)`` points (m): ``(K,)`` bool, boundary inclusive."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        a = self.polygon
        b = np.roll(a, -1, axis=0)
        px, py = pts[:, 0:1], pts[:, 1:2]  # (K, 1)
        ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]  # (P,)
        straddle = (ay > py) != (by > py)  # (K, P)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = ax + (py - ay) * (bx - ax) / (by - ay)
        inside = np.count_nonzero(straddle & (px < x_cross), axis=1) % 2 == 1
        # boundary: distance to any edge below a tolerance
        ex, ey = bx - ax, by - ay
        len2 = ex * ex + ey * ey
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(len2 > 0, ((px - ax) * ex + (py - ay) * ey) / len2, 0.0)
        t = np.clip(t, 0.0, 1.0)
        dx, dy = ax + t * ex - px, ay + t * ey - py
        on_edge = np.any(dx * dx + dy * dy <= 1e-18, axis=1)
        return inside | on_edge

    def contains(self, xy: Any) -> bool:
        """Whether the point ``xy`` (m, map frame) lies in the zone (boundary inclusive)."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1)
        if p.shape != (2,):
            raise ValueError(
                f"contains() takes one (x, y) point, got shape {np.shape(xy)}; use contains_many"
            )
        return bool(self.contains_many(p[None, :])[0])


# ---------------------------------------------------------------------- geometry helpers
def cast_rays(walls: np.ndarray, origins: Any, directions: Any, max_range: float = MAX_WIDTH) -> np.ndarray:
    """Distance (m) along each ray to the first wall segment it hits, capped at ``max_range``.

    Args:
        walls: ``(M, 4)`` segments ``x1, y1, x2, y2`` (m, map frame).
        origins: ``(K, 2)`` ray origins (m, map frame).
        directions: ``(K, 2)`` unit directions.
        max_range: cap (m) for rays that hit nothing nearer.

    Returns:
        ``(K,)`` float64 distances. Vectorized over rays × segments, in chunks to bound memory.
    """
    o = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    u = np.asarray(directions, dtype=np.float64).reshape(-1, 2)
    w = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
    out = np.full(len(o), float(max_range))
    if len(o) == 0 or len(w) == 0:
        return out
    wlo = np.minimum(w[:, 0:2], w[:, 2:4])
    whi = np.maximum(w[:, 0:2], w[:, 2:4])
    chunk = max(1, min(_RAY_CHUNK, _RAY_CHUNK_ELEMENTS // len(w)))
    for k0 in range(0, len(o), chunk):
        oc = o[k0 : k0 + chunk]
        # cull walls outside the chunk's reach (origins' bounding box grown by max_range)
        keep = np.all((whi >= oc.min(axis=0) - max_range) & (wlo <= oc.max(axis=0) + max_range), axis=1)
        if not keep.any():
            continue
        wk = w[keep]
        ax, ay = wk[:, 0], wk[:, 1]
        ex, ey = wk[:, 2] - ax, wk[:, 3] - ay
        ox, oy = oc[:, 0:1], oc[:, 1:2]
        ux, uy = u[k0 : k0 + chunk, 0:1], u[k0 : k0 + chunk, 1:2]
        den = ux * ey - uy * ex  # cross(u, e)
        wx, wy = ax - ox, ay - oy  # a - o
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (wx * ey - wy * ex) / den  # distance along the ray
            r = (wx * uy - wy * ux) / den  # parameter along the segment
        hit = (den != 0) & (s >= 0) & (r >= 0) & (r <= 1)
        s = np.where(hit, s, np.inf)
        out[k0 : k0 + chunk] = np.minimum(s.min(axis=1), max_range)
    return out


def free_width(
    walls: np.ndarray,
    points: Any,
    tangents: Any,
    max_width: float = MAX_WIDTH,
    window: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Free width across a direction at each point (m, map frame).

    Rays are cast perpendicular to ``tangents`` both ways against the walls. With ``window`` > 0 the
    wall end points within ±``window`` along the tangent also bound the width; this catches gaps in
    walls drawn as single lines, where a perpendicular ray in the wall's own line runs parallel to the
    wall and never hits it. A wall end point on the point's tangent line gives zero width.

    Returns:
        ``(width, left, right)``, each ``(K,)``: ``left`` along the left normal (tangent rotated
        +90°), ``right`` the other way (each capped at ``max_width``), and
        ``width = min(left + right, max_width)``.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    t = np.asarray(tangents, dtype=np.float64).reshape(-1, 2)
    n = np.stack([-t[:, 1], t[:, 0]], axis=1)
    both = cast_rays(walls, np.vstack([p, p]), np.vstack([n, -n]), max_width)
    left, right = both[: len(p)], both[len(p) :]
    w = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
    if window > 0 and len(p) and len(w):
        all_ends = np.vstack([w[:, 0:2], w[:, 2:4]])  # (2M, 2)
        chunk = max(1, min(_RAY_CHUNK, _RAY_CHUNK_ELEMENTS // len(all_ends)))
        for k0 in range(0, len(p), chunk):
            sl = slice(k0, k0 + chunk)
            pc = p[sl]
            reach = window + max_width
            keep = np.all((all_ends >= pc.min(axis=0) - reach) & (all_ends <= pc.max(axis=0) + reach), axis=1)
            if not keep.any():
                continue
            ends = all_ends[keep]
            rel = ends[None, :, :] - pc[:, None, :]  # (k, m, 2)
            along = np.einsum("kmi,ki->km", rel, t[sl])
            lateral = np.einsum("kmi,ki->km", rel, n[sl])
            near = np.abs(along) <= window
            on_line = near & (np.abs(lateral) <= 1e-9)
            lft = np.where(near & (lateral > 0), lateral, np.inf).min(axis=1)
            rgt = np.where(near & (lateral < 0), -lateral, np.inf).min(axis=1)
            blocked = on_line.any(axis=1)
            left[sl] = np.where(blocked, 0.0, np.minimum(left[sl], lft))
            right[sl] = np.where(blocked, 0.0, np.minimum(right[sl], rgt))
    return np.minimum(left + right, max_width), left, right


def clip_to_box(poly: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray:
    """Clip a convex or simple polygon ``(P, 2)`` to an axis-aligned box (Sutherland–Hodgman)."""
    xmin, ymin, xmax, ymax = box
    pts = [tuple(p) for p in np.asarray(poly, dtype=np.float64)]
    for axis, bound, keep_less in ((0, xmin, False), (0, xmax, True), (1, ymin, False), (1, ymax, True)):
        if not pts:
            break

        def inside(
            q: tuple[float, ...], axis: int = axis, bound: float = bound, keep_less: bool = keep_less
        ) -> bool:
            return q[axis] <= bound if keep_less else q[axis] >= bound

        out: list[tuple[float, ...]] = []
        for i, cur in enumerate(pts):
            prev = pts[i - 1]
            if inside(cur):
                if not inside(prev):
                    out.append(_intersect(prev, cur, axis, bound))
                out.append(cur)
            elif inside(prev):
                out.append(_intersect(prev, cur, axis, bound))
        pts = out
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2)


def _intersect(p: tuple[float, ...], q: tuple[float, ...], axis: int, bound: float) -> tuple[float, ...]:
    f = (bound - p[axis]) / (q[axis] - p[axis])
    x = p[0] + f * (q[0] - p[0])
    y = p[1] + f * (q[1] - p[1])
    return (bound, y) if axis == 0 else (x, bound)


def narrow_threshold(robot_width: float, margin: float) -> float:
    """Free width (m) below which an edge stretch is a narrow passage: 2·(robot_width + 2·margin)."""
    return 2.0 * (robot_width + 2.0 * margin)


# ---------------------------------------------------------------------- derivation
def _wall_orientation(
    walls: np.ndarray, centres: np.ndarray, radius: float, fallback: np.ndarray
) -> np.ndarray:
    """Dominant wall direction (rad, mod 90°) near each centre: the length-weighted circular mean of
    4·angle over the wall segments within ``radius`` (m); ``fallback`` where no wall is that near."""
    if len(walls) == 0:
        return fallback
    a, b = walls[:, 0:2], walls[:, 2:4]
    d = b - a
    len2 = np.einsum("ij,ij->i", d, d)
    rel = centres[:, None, :] - a[None, :, :]  # (H, M, 2)
    t = np.clip(np.einsum("hmi,mi->hm", rel, d) / np.where(len2 > 0, len2, 1.0), 0.0, 1.0)
    closest = a[None] + t[:, :, None] * d[None]
    dist = np.linalg.norm(closest - centres[:, None, :], axis=2)
    weight = np.where(dist <= radius, np.sqrt(len2)[None, :], 0.0)
    phi4 = 4.0 * np.arctan2(d[:, 1], d[:, 0])
    sx, cx = weight @ np.sin(phi4), weight @ np.cos(phi4)
    have = np.hypot(sx, cx) > 1e-9
    return np.where(have, 0.25 * np.arctan2(sx, cx), fallback)


def _junction_zones(mapdata: MapData, box: tuple[float, float, float, float]) -> list[ConflictZone]:
    """Rectangles around nodes of degree ≥ 3 (see the module docstring for the sizing rule)."""
    g = mapdata.graph
    walls = mapdata.walls
    hubs = np.flatnonzero(g.degrees >= 3)
    if len(hubs) == 0:
        return []
    nodes, edges, lengths = g.nodes, g.edges, g.edge_lengths
    probe = np.asarray(JUNCTION_PROBE)

    # 1. corridor width along every incident edge: the narrowest probe on that edge near the node
    pts: list[np.ndarray] = []
    tans: list[np.ndarray] = []
    owner: list[int] = []  # incident-edge slot per probe point
    slot_hub: list[int] = []  # hub position per incident-edge slot
    theta = np.zeros(len(hubs))
    for h_pos, h in enumerate(hubs.tolist()):
        phis: list[float] = []
        for e in np.flatnonzero((edges[:, 0] == h) | (edges[:, 1] == h)).tolist():
            length = float(lengths[e])
            if length <= 0:
                continue
            other = int(edges[e, 1] if edges[e, 0] == h else edges[e, 0])
            tan = (nodes[other] - nodes[h]) / length
            phis.append(math.atan2(tan[1], tan[0]))
            ds = np.unique(np.minimum(probe, 0.5 * length))
            pts.append(nodes[h] + ds[:, None] * tan)
            tans.append(np.repeat(tan[None, :], len(ds), axis=0))
            owner.extend([len(slot_hub)] * len(ds))
            slot_hub.append(h_pos)
        if phis:  # fallback orientation (mod 90°): the best fit to the incident edges
            ph = np.asarray(phis)
            theta[h_pos] = 0.25 * math.atan2(float(np.sin(4 * ph).sum()), float(np.cos(4 * ph).sum()))
    theta = _wall_orientation(walls, nodes[hubs], JUNCTION_MAX_SIDE, theta)
    per_slot = np.full(len(slot_hub), np.inf)
    if pts:
        width = free_width(walls, np.vstack(pts), np.vstack(tans), window=0.5 * SAMPLE_STEP)[0]
        np.minimum.at(per_slot, np.asarray(owner, dtype=np.int64), width)
    hub_of_slot = np.asarray(slot_hub)
    side = np.array(
        [
            float(np.median(per_slot[hub_of_slot == i])) if np.any(hub_of_slot == i) else 0.0
            for i in range(len(hubs))
        ]
    )
    side = np.clip(side, JUNCTION_MIN_SIDE, JUNCTION_MAX_SIDE)
    half = 0.5 * side

    # 2. shrink each half-axis of the square to the walls: a fan of parallel rays, median distance
    c, s_ = np.cos(theta), np.sin(theta)
    axes = np.stack(
        [np.stack([c, s_], 1), np.stack([-s_, c], 1), np.stack([-c, -s_], 1), np.stack([s_, -c], 1)], 1
    )
    centre = nodes[hubs]  # (H, 2); axes (H, 4, 2): +u, +v, -u, -v
    d_axis = cast_rays(walls, np.repeat(centre, 4, axis=0), axes.reshape(-1, 2), MAX_WIDTH).reshape(-1, 4)
    fan = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    origins = np.empty((len(hubs), 4, len(fan), 2))
    for k in range(4):
        lat_pos, lat_neg = (k + 1) % 4, (k + 3) % 4  # the two perpendicular half-axes
        reach = 0.8 * np.minimum(
            half[:, None], np.where(fan[None, :] >= 0, d_axis[:, [lat_pos]], d_axis[:, [lat_neg]])
        )
        origins[:, k] = centre[:, None, :] + (np.abs(fan)[None, :] * reach)[:, :, None] * np.where(
            fan[None, :, None] >= 0, axes[:, None, lat_pos], axes[:, None, lat_neg]
        )
    dirs = np.repeat(axes[:, :, None, :], len(fan), axis=2)
    d_fan = cast_rays(walls, origins.reshape(-1, 2), dirs.reshape(-1, 2), MAX_WIDTH).reshape(
        len(hubs), 4, len(fan)
    )
    extent = np.clip(np.median(d_fan, axis=2), 0.05, half[:, None])  # (H, 4): +u, +v, -u, -v

    zones: list[ConflictZone] = []
    for i, h in enumerate(hubs.tolist()):
        eu, ev, eu_, ev_ = extent[i]
        u, v = axes[i, 0], axes[i, 1]
        rect = centre[i] + np.array(
            [-eu_ * u - ev_ * v, eu * u - ev_ * v, eu * u + ev * v, -eu_ * u + ev * v]
        )
        poly = clip_to_box(rect, box)
        if len(poly) >= 3 and abs(_polygon_area(poly)) > 1e-9:
            zones.append(ConflictZone(f"{JUNCTION}-{h}", poly, JUNCTION))
    return zones


def _is_wedge(widths: np.ndarray, step: float) -> bool:
    """Whether free widths sampled every ``step`` m from a dead end inward open up like a wedge (a room
    corner): by more than :data:`WEDGE_SLOPE` m per m overall, and steadily (every step at least half
    that), unlike a doorway or a corridor mouth, where the width jumps at one place."""
    if len(widths) < 3 or step <= 0:
        return False
    inc = np.diff(widths)
    overall = (widths[-1] - widths[0]) / (step * (len(widths) - 1))
    return bool(overall > WEDGE_SLOPE and np.all(inc > 0.5 * WEDGE_SLOPE * step))


def _passage_zones(
    mapdata: MapData, threshold: float, box: tuple[float, float, float, float]
) -> list[ConflictZone]:
    g = mapdata.graph
    if g.num_edges == 0:
        return []
    nodes, edges, lengths = g.nodes, g.edges, g.edge_lengths
    counts = np.where(lengths > 0, np.maximum(2, np.ceil(lengths / SAMPLE_STEP).astype(np.int64) + 1), 0)
    total = int(counts.sum())
    if total == 0:
        return []
    edge_of = np.repeat(np.arange(g.num_edges), counts)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    k_in_edge = np.arange(total) - np.repeat(start, counts)
    denom = np.maximum(np.repeat(counts, counts) - 1, 1)
    s_along = k_in_edge / denom * np.repeat(lengths, counts)  # m from the edge's first node
    a = nodes[edges[:, 0]]
    safe_len = np.where(lengths > 0, lengths, 1.0)
    tan = (nodes[edges[:, 1]] - a) / safe_len[:, None]
    pts = a[edge_of] + s_along[:, None] * tan[edge_of]
    width, left, right = free_width(mapdata.walls, pts, tan[edge_of], window=0.5 * SAMPLE_STEP)
    narrow = width < threshold

    zones: list[ConflictZone] = []
    ext = PASSAGE_EXTENSION
    leaf = g.degrees == 1
    for e in np.unique(edge_of[narrow]).tolist():
        sl = slice(int(start[e]), int(start[e] + counts[e]))
        nar, s_e, le, ri, wi = narrow[sl], s_along[sl], left[sl], right[sl], width[sl]
        length = float(lengths[e])
        leaf0, leaf1 = bool(leaf[edges[e, 0]]), bool(leaf[edges[e, 1]])
        # a dead end in a room corner: the width opens up steadily away from the leaf node (a wedge)
        step = float(s_e[1] - s_e[0])
        k_probe = min(len(wi) - 1, round(WEDGE_PROBE / max(step, 1e-12)))
        if leaf0 and nar[0] and _is_wedge(wi[: k_probe + 1], step):
            nar = nar.copy()
            nar[: int(np.argmin(nar)) if not nar.all() else len(nar)] = False
        if leaf1 and nar[-1] and _is_wedge(wi[::-1][: k_probe + 1], step):
            nar = nar.copy()
            tail = int(np.argmin(nar[::-1])) if not nar.all() else len(nar)
            nar[len(nar) - tail :] = False
        if not nar.any():
            continue
        # runs of consecutive narrow samples
        padded = np.concatenate([[False], nar, [False]]).astype(np.int8)
        change = np.diff(padded)
        run_lo, run_hi = np.flatnonzero(change == 1), np.flatnonzero(change == -1) - 1
        merged: list[list[int]] = []
        for lo, hi in zip(run_lo.tolist(), run_hi.tolist(), strict=True):
            if merged and s_e[merged[-1][1]] + ext >= s_e[lo] - ext:
                merged[-1][1] = hi
            else:
                merged.append([lo, hi])
        for k, (lo, hi) in enumerate(merged):
            sel = np.arange(lo, hi + 1)
            sel = sel[nar[sel]]
            l_ext, r_ext = float(le[sel].max()), float(ri[sel].max())
            s0, s1 = float(s_e[lo]) - ext, float(s_e[hi]) + ext
            if leaf0:  # never extend past a dead end
                s0 = max(s0, 0.0)
            if leaf1:
                s1 = min(s1, length)
            t = tan[e]
            nrm = np.array([-t[1], t[0]])
            p0 = a[e] + s0 * t
            p1 = a[e] + s1 * t
            rect = np.array([p0 - r_ext * nrm, p1 - r_ext * nrm, p1 + l_ext * nrm, p0 + l_ext * nrm])
            poly = clip_to_box(rect, box)
            if len(poly) >= 3 and abs(_polygon_area(poly)) > 1e-9:
                zones.append(ConflictZone(f"{PASSAGE}-{e}-{k}", poly, PASSAGE))
    return zones


def derive_zones(mapdata: MapData, robot_width: float, margin: float) -> list[ConflictZone]:
    """Derive conflict zones for a map that has none (see the module docstring).

    Args:
        mapdata: the map (walls and navigation graph, metres, map frame).
        robot_width: the widest robot's width (m), > 0.
        margin: safety margin (m) on each side of a robot, ≥ 0.

    Returns:
        Junction zones ordered by node id, then passage zones ordered by edge and position along it;
        every polygon lies within ``mapdata.bounds()``. Deterministic.
    """
    if not (math.isfinite(robot_width) and robot_width > 0):
        raise ValueError(f"robot_width must be a positive number of metres, got {robot_width!r}")
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be a non-negative number of metres, got {margin!r}")
    box = mapdata.bounds()
    return _junction_zones(mapdata, box) + _passage_zones(mapdata, narrow_threshold(robot_width, margin), box)


def plot_zones(mapdata: MapData, zones: list[ConflictZone], out_png: str | Path) -> Path:
    """Draw walls (black), the navigation graph (light grey) and zones (translucent, labelled) to a PNG.

    Uses matplotlib's Agg canvas directly (no pyplot, no global backend change). Returns the path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    out = Path(out_png)
    xmin, ymin, xmax, ymax = mapdata.bounds()
    span = max(xmax - xmin, ymax - ymin, 1e-6)
    fig = Figure(figsize=(max(4.0, 10.0 * (xmax - xmin) / span), max(4.0, 10.0 * (ymax - ymin) / span)))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    w = mapdata.walls
    ax.add_collection(LineCollection(w.reshape(-1, 2, 2), colors="black", linewidths=1.0, zorder=3))
    g = mapdata.graph
    if g.num_edges:
        ax.add_collection(
            LineCollection(g.edge_segments().reshape(-1, 2, 2), colors="0.8", linewidths=0.8, zorder=1)
        )
    ax.scatter(g.nodes[:, 0], g.nodes[:, 1], s=6, color="0.7", zorder=2)
    colours = {JUNCTION: "tab:orange", PASSAGE: "tab:blue"}
    for z in zones:
        colour = colours.get(z.kind, "tab:green")
        ax.add_patch(
            Polygon(z.polygon, closed=True, facecolor=colour, edgecolor=colour, alpha=0.35, zorder=4)
        )
        cx, cy = z.centroid
        ax.annotate(z.name, (cx, cy), fontsize=6, ha="center", va="center", zorder=5)
    pad = 0.02 * span
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{mapdata.name}: {len(zones)} conflict zones")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    return out
