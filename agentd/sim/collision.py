"""Footprint contact tests: robot–robot (rectangles) and robot–wall (rectangle vs segment).

Everything here is numpy-vectorized because the simulator calls it every step (up to ~50 robots and
thousands of wall segments) and the metrics call it over whole episodes at once.

Frames and units: poses are ``(x, y, θ)`` in the map frame (m, m, rad); a robot's body is its
:class:`~agentd.core.types.Footprint` rectangle, ``length`` along body x and ``width`` along body y,
centred ``base_link_offset`` metres ahead of the base link. Walls are segments ``x1, y1, x2, y2`` (m)
in the map frame.

Convention: bodies that merely *touch* (within :data:`TOUCH_TOL` = 1e-9 m) are not in contact.

Internally a rectangle is an *oriented box*: its centre ``c``, heading ``(cos θ, sin θ)`` and half
extents ``hl`` (along body x) and ``hw`` (along body y). Oriented-box overlap uses the
separating-axis theorem on the four edge normals; box–segment intersection transforms the segment
into the box frame and clips it against the axis-aligned box (Liang–Barsky).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agentd.core.types import Footprint

#: Overlaps (m) at or below this count as touching, i.e. no contact.
TOUCH_TOL = 1e-9


@dataclass(frozen=True, slots=True)
class OrientedBoxes:
    """A batch of rectangles in the map frame; every field has the same leading shape ``S``.

    * ``cx, cy``: centre (m), map frame.
    * ``c, s``: cos θ and sin θ of the body heading.
    * ``hl, hw``: half length (along body x) and half width (along body y) (m).
    """

    cx: np.ndarray
    cy: np.ndarray
    c: np.ndarray
    s: np.ndarray
    hl: np.ndarray
    hw: np.ndarray

    @property
    def shape(self) -> tuple[int, ...]:
        return self.cx.shape

    def ravel(self) -> OrientedBoxes:
        """The same boxes flattened to shape (K,)."""
        return OrientedBoxes(*(np.ravel(a) for a in self._fields()))

    def take(self, idx: np.ndarray) -> OrientedBoxes:
        """Boxes ``idx`` of a flat batch (fancy indexing along the only axis)."""
        return OrientedBoxes(*(a[idx] for a in self._fields()))

    def _fields(self) -> tuple[np.ndarray, ...]:
        return (self.cx, self.cy, self.c, self.s, self.hl, self.hw)

    @property
    def circumradius(self) -> np.ndarray:
        """Radius (m) of the circle about the rectangle's centre that contains it."""
        return np.hypot(self.hl, self.hw)

    def aabb(self) -> np.ndarray:
        """Axis-aligned bounding boxes ``xmin, ymin, xmax, ymax`` (m), shape ``S + (4,)``."""
        ac, as_ = np.abs(self.c), np.abs(self.s)
        ex = self.hl * ac + self.hw * as_
        ey = self.hl * as_ + self.hw * ac
        return np.stack([self.cx - ex, self.cy - ey, self.cx + ex, self.cy + ey], axis=-1)


def footprint_arrays(footprints: Sequence[Footprint]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(offset, half_length, half_width)`` arrays (m), shape (N,) each, of N footprints."""
    off = np.array([f.base_link_offset for f in footprints], dtype=float)
    hl = np.array([f.length / 2 for f in footprints], dtype=float)
    hw = np.array([f.width / 2 for f in footprints], dtype=float)
    return off, hl, hw


def oriented_boxes(poses: np.ndarray, footprints: Sequence[Footprint]) -> OrientedBoxes:
    """The footprint rectangles of robots at ``poses``.

    ``poses`` has shape ``(..., N, 3)`` (x, y, θ in the map frame; any leading axes, e.g. time) and
    ``footprints`` has N entries; the result has shape ``(..., N)``.
    """
    poses = np.asarray(poses, dtype=float)
    off, hl, hw = footprint_arrays(footprints)
    if poses.shape[-1] != 3 or poses.shape[-2] != len(off):
        raise ValueError(f"poses shape {poses.shape} does not match {len(off)} footprints")
    c, s = np.cos(poses[..., 2]), np.sin(poses[..., 2])
    return OrientedBoxes(
        cx=poses[..., 0] + off * c,
        cy=poses[..., 1] + off * s,
        c=c,
        s=s,
        hl=np.broadcast_to(hl, c.shape),
        hw=np.broadcast_to(hw, c.shape),
    )


def footprint_polygons(poses: np.ndarray, footprints: Sequence[Footprint]) -> np.ndarray:
    """Footprint corners in the map frame (m), shape (N, 4, 2) (or ``(..., N, 4, 2)``).

    Corner order is that of :meth:`Footprint.corners`: counter-clockwise from front-left.
    """
    poses = np.asarray(poses, dtype=float)
    body = np.stack([f.corners() for f in footprints]) if len(footprints) else np.zeros((0, 4, 2))
    c = np.cos(poses[..., 2])[..., None]
    s = np.sin(poses[..., 2])[..., None]
    bx, by = body[..., 0], body[..., 1]
    x = poses[..., 0][..., None] + c * bx - s * by
    y = poses[..., 1][..., None] + s * bx + c * by
    return np.stack([x, y], axis=-1)


# ---------------------------------------------------------------------------------------------
# robot–robot


def boxes_overlap(a: OrientedBoxes, b: OrientedBoxes, tol: float = TOUCH_TOL) -> np.ndarray:
    """Element-wise separating-axis test of box ``a[k]`` against ``b[k]`` (same shapes).

    True where the rectangles overlap by more than ``tol`` (m) on every one of the four candidate
    axes (the two edge normals of each box).
    """
    dx, dy = b.cx - a.cx, b.cy - a.cy
    # |u_a·u_b|, |u_a·v_b|, ... with u = (c, s) along body x and v = (−s, c) along body y.
    cc = np.abs(a.c * b.c + a.s * b.s)  # |u_a·u_b| = |v_a·v_b|
    cs = np.abs(a.s * b.c - a.c * b.s)  # |u_a·v_b| = |v_a·u_b|
    hit = np.abs(dx * a.c + dy * a.s) < a.hl + b.hl * cc + b.hw * cs - tol  # axis u_a
    hit &= np.abs(-dx * a.s + dy * a.c) < a.hw + b.hl * cs + b.hw * cc - tol  # axis v_a
    hit &= np.abs(dx * b.c + dy * b.s) < b.hl + a.hl * cc + a.hw * cs - tol  # axis u_b
    hit &= np.abs(-dx * b.s + dy * b.c) < b.hw + a.hl * cs + a.hw * cc - tol  # axis v_b
    return hit


def pair_contact_flags(boxes: OrientedBoxes, chunk: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contact flags of every robot pair at every sample of a trajectory.

    ``boxes`` has shape (T, N). Returns ``(flags, i, j)``: ``flags`` (T, P) bool for the
    P = N(N−1)/2 pairs ``(i[p], j[p])``, i < j. A circle pre-check (centre distance against the sum
    of circumradii) skips far-apart pairs; time is processed in chunks of ``chunk`` samples to bound
    memory.
    """
    t_len, n = boxes.shape
    ii, jj = np.triu_indices(n, 1)
    flags = np.zeros((t_len, len(ii)), dtype=bool)
    if len(ii) == 0 or t_len == 0:
        return flags, ii, jj
    rad = boxes.circumradius
    for t0 in range(0, t_len, chunk):
        sl = slice(t0, min(t_len, t0 + chunk))
        dx = boxes.cx[sl][:, jj] - boxes.cx[sl][:, ii]
        dy = boxes.cy[sl][:, jj] - boxes.cy[sl][:, ii]
        rsum = rad[sl][:, ii] + rad[sl][:, jj]
        tt, pp = np.nonzero(dx * dx + dy * dy < rsum * rsum)
        if len(tt) == 0:
            continue
        tt_abs = tt + t0
        a = _pick(boxes, tt_abs, ii[pp])
        b = _pick(boxes, tt_abs, jj[pp])
        flags[tt_abs, pp] = boxes_overlap(a, b)
    return flags, ii, jj


def _pick(boxes: OrientedBoxes, t: np.ndarray, i: np.ndarray) -> OrientedBoxes:
    return OrientedBoxes(*(f[t, i] for f in boxes._fields()))


def robot_robot_contacts(poses: np.ndarray, footprints: Sequence[Footprint]) -> set[tuple[int, int]]:
    """Pairs ``(i, j)``, i < j, of robots whose footprint rectangles overlap (touching is no contact).

    ``poses`` (N, 3) in the map frame (m, m, rad); ``footprints`` N entries.
    """
    boxes = oriented_boxes(np.asarray(poses, dtype=float)[None], footprints)
    flags, ii, jj = pair_contact_flags(boxes)
    return {(int(ii[p]), int(jj[p])) for p in np.flatnonzero(flags[0])}


# ---------------------------------------------------------------------------------------------
# robot–wall


def _as_walls(walls: np.ndarray) -> np.ndarray:
    w = np.asarray(walls, dtype=float)
    if w.size == 0:
        return np.zeros((0, 4))
    if w.ndim != 2 or w.shape[1] != 4:
        raise ValueError(f"walls must have shape (M, 4), got {w.shape}")
    return w


def _segments_hit_aabb(
    x0: np.ndarray,
    y0: np.ndarray,
    x1: np.ndarray,
    y1: np.ndarray,
    xmin: np.ndarray | float,
    ymin: np.ndarray | float,
    xmax: np.ndarray | float,
    ymax: np.ndarray | float,
) -> np.ndarray:
    """Liang–Barsky: does segment (x0, y0)→(x1, y1) meet the closed box [xmin, xmax] × [ymin, ymax]?

    Element-wise over broadcastable arrays. A segment lying inside the box counts.
    """
    dx, dy = x1 - x0, y1 - y0
    t_in = np.zeros(np.broadcast(x0, xmin).shape)
    t_out = np.ones_like(t_in)
    ok = np.ones(t_in.shape, dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for p, q in ((-dx, x0 - xmin), (dx, xmax - x0), (-dy, y0 - ymin), (dy, ymax - y0)):
            p = np.broadcast_to(p, t_in.shape)
            q = np.broadcast_to(q, t_in.shape)
            par = p == 0
            ok &= ~(par & (q < 0))
            r = q / p
            t_in = np.where(p < 0, np.maximum(t_in, r), t_in)
            t_out = np.where(p > 0, np.minimum(t_out, r), t_out)
    return ok & (t_in <= t_out)


def _box_segment_hits(
    boxes: OrientedBoxes, walls: np.ndarray, k: np.ndarray, m: np.ndarray, tol: float
) -> np.ndarray:
    """Exact test of flat box ``k[p]`` against wall ``m[p]``, shape (P,) bool."""
    cx, cy, c, s = boxes.cx[k], boxes.cy[k], boxes.c[k], boxes.s[k]
    hl, hw = boxes.hl[k] - tol, boxes.hw[k] - tol
    w = walls[m]
    ax, ay = w[:, 0] - cx, w[:, 1] - cy
    bx, by = w[:, 2] - cx, w[:, 3] - cy
    # endpoints in the box frame: (along body x, along body y)
    u0, v0 = ax * c + ay * s, -ax * s + ay * c
    u1, v1 = bx * c + by * s, -bx * s + by * c
    return _segments_hit_aabb(u0, v0, u1, v1, -hl, -hw, hl, hw)


class WallGrid:
    """A uniform-grid index of wall segments, built once per map, for fast box culling.

    The map's bounding box is cut into square cells of ``cell_size`` metres; each wall is listed in
    every cell its segment passes through (compressed-row arrays, so a query is a few numpy
    gathers). ``cell_size`` defaults to 1 m, enlarged if the grid would exceed ``max_cells`` cells.
    """

    def __init__(self, walls: np.ndarray, cell_size: float = 1.0, max_cells: int = 4_000_000) -> None:
        self.walls = _as_walls(walls)
        w = self.walls
        if len(w):
            lo = np.minimum(w[:, :2], w[:, 2:]).min(axis=0)
            hi = np.maximum(w[:, :2], w[:, 2:]).max(axis=0)
        else:
            lo, hi = np.zeros(2), np.ones(2)
        span = np.maximum(hi - lo, 1e-6)
        cell = float(cell_size)
        if cell <= 0:
            raise ValueError("cell_size must be positive")
        while np.prod(np.floor(span / cell) + 1) > max_cells:
            cell *= 2.0
        self.cell_size = cell
        self.origin = lo - 1e-6
        self.nx, self.ny = (np.floor((hi + 1e-6 - self.origin) / cell).astype(int) + 1).tolist()
        self._build()

    def _cell_range(
        self, xmin: np.ndarray, ymin: np.ndarray, xmax: np.ndarray, ymax: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Inclusive cell index ranges (unclipped) covering the given map-frame boxes (m)."""
        cs, (ox, oy) = self.cell_size, self.origin
        ix0 = np.floor((xmin - ox) / cs).astype(np.int64)
        iy0 = np.floor((ymin - oy) / cs).astype(np.int64)
        ix1 = np.floor((xmax - ox) / cs).astype(np.int64)
        iy1 = np.floor((ymax - oy) / cs).astype(np.int64)
        return ix0, iy0, ix1, iy1

    def _build(self) -> None:
        w = self.walls
        m = len(w)
        n_cells = self.nx * self.ny
        if m == 0:
            self._ptr = np.zeros(n_cells + 1, dtype=np.int64)
            self._idx = np.zeros(0, dtype=np.int64)
            return
        ix0, iy0, ix1, iy1 = self._cell_range(
            np.minimum(w[:, 0], w[:, 2]),
            np.minimum(w[:, 1], w[:, 3]),
            np.maximum(w[:, 0], w[:, 2]),
            np.maximum(w[:, 1], w[:, 3]),
        )
        ix0, iy0 = np.clip(ix0, 0, self.nx - 1), np.clip(iy0, 0, self.ny - 1)
        ix1, iy1 = np.clip(ix1, 0, self.nx - 1), np.clip(iy1, 0, self.ny - 1)
        sx, sy = ix1 - ix0 + 1, iy1 - iy0 + 1
        counts = sx * sy
        wall = np.repeat(np.arange(m), counts)
        k = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        syr = sy[wall]
        cx = ix0[wall] + k // syr
        cy = iy0[wall] + k % syr
        # keep only the cells the segment actually crosses (slightly enlarged cell boxes)
        cs, (ox, oy), eps = self.cell_size, self.origin, 1e-6
        keep = _segments_hit_aabb(
            w[wall, 0],
            w[wall, 1],
            w[wall, 2],
            w[wall, 3],
            ox + cx * cs - eps,
            oy + cy * cs - eps,
            ox + (cx + 1) * cs + eps,
            oy + (cy + 1) * cs + eps,
        )
        wall, cell = wall[keep], (cx * self.ny + cy)[keep]
        order = np.argsort(cell, kind="stable")
        self._idx = wall[order]
        self._ptr = np.concatenate([[0], np.cumsum(np.bincount(cell, minlength=n_cells))])

    def candidates(self, aabbs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidate (box, wall) pairs for axis-aligned boxes ``aabbs`` (K, 4) ``xmin, ymin, xmax, ymax``.

        Returns index arrays ``(k, m)``: wall ``m[p]`` passes through a grid cell overlapped by box
        ``k[p]``. Every wall that meets a box is listed; pairs may repeat.
        """
        aabbs = np.asarray(aabbs, dtype=float).reshape(-1, 4)
        ix0, iy0, ix1, iy1 = self._cell_range(aabbs[:, 0], aabbs[:, 1], aabbs[:, 2], aabbs[:, 3])
        valid = (ix1 >= 0) & (iy1 >= 0) & (ix0 < self.nx) & (iy0 < self.ny)
        valid &= np.isfinite(aabbs).all(axis=1)
        kk = np.flatnonzero(valid)
        if len(kk) == 0 or len(self._idx) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        ix0, iy0 = np.clip(ix0[kk], 0, self.nx - 1), np.clip(iy0[kk], 0, self.ny - 1)
        ix1, iy1 = np.clip(ix1[kk], 0, self.nx - 1), np.clip(iy1[kk], 0, self.ny - 1)
        sx, sy = ix1 - ix0 + 1, iy1 - iy0 + 1
        out_k, out_m = [], []
        for dx in range(int(sx.max())):
            for dy in range(int(sy.max())):
                sel = (dx < sx) & (dy < sy)
                if not sel.any():
                    continue
                cell = (ix0[sel] + dx) * self.ny + iy0[sel] + dy
                start = self._ptr[cell]
                cnt = self._ptr[cell + 1] - start
                total = int(cnt.sum())
                if total == 0:
                    continue
                off = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
                out_k.append(np.repeat(kk[sel], cnt))
                out_m.append(self._idx[np.repeat(start, cnt) + off])
        if not out_k:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        return np.concatenate(out_k), np.concatenate(out_m)


def _bbox_candidates(
    aabbs: np.ndarray, walls: np.ndarray, chunk_elems: int = 2_000_000
) -> tuple[np.ndarray, np.ndarray]:
    """Brute-force (box, wall) pairs whose axis-aligned bounding boxes overlap."""
    wlo = np.minimum(walls[:, :2], walls[:, 2:])
    whi = np.maximum(walls[:, :2], walls[:, 2:])
    step = max(1, chunk_elems // max(1, len(walls)))
    out_k, out_m = [], []
    for k0 in range(0, len(aabbs), step):
        a = aabbs[k0 : k0 + step]
        ov = (
            (a[:, None, 0] <= whi[None, :, 0])
            & (a[:, None, 2] >= wlo[None, :, 0])
            & (a[:, None, 1] <= whi[None, :, 1])
            & (a[:, None, 3] >= wlo[None, :, 1])
        )
        k, m = np.nonzero(ov)
        out_k.append(k + k0)
        out_m.append(m)
    if not out_k:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(out_k), np.concatenate(out_m)


def boxes_hit_walls(
    boxes: OrientedBoxes,
    walls: np.ndarray,
    wall_index: WallGrid | None = None,
    tol: float = TOUCH_TOL,
) -> np.ndarray:
    """For each box (any shape S), whether any wall segment intersects it; bool array of shape S.

    A segment intersects a box if it crosses an edge or lies inside; segments that only touch the
    boundary (within ``tol`` m) do not count. Walls are culled by bounding box: through
    ``wall_index`` (a :class:`WallGrid` built from the same ``walls``) when given, otherwise by a
    brute-force bounding-box comparison (fine for maps of a few hundred segments).
    """
    walls = _as_walls(walls)
    shape = boxes.shape
    flat = boxes.ravel()
    hit = np.zeros(flat.shape, dtype=bool)
    if len(walls) == 0 or hit.size == 0:
        return hit.reshape(shape)
    aabbs = flat.aabb()
    if wall_index is not None:
        if len(wall_index.walls) != len(walls):
            raise ValueError("wall_index was built from a different wall set")
        k, m = wall_index.candidates(aabbs)
        if len(k):  # exact bbox test before the clipping test: cheap and removes most pairs
            wlo = np.minimum(walls[m, :2], walls[m, 2:])
            whi = np.maximum(walls[m, :2], walls[m, 2:])
            a = aabbs[k]
            ov = (
                (a[:, 0] <= whi[:, 0])
                & (a[:, 2] >= wlo[:, 0])
                & (a[:, 1] <= whi[:, 1])
                & (a[:, 3] >= wlo[:, 1])
            )
            k, m = k[ov], m[ov]
    else:
        k, m = _bbox_candidates(aabbs, walls)
    if len(k):
        hit[k[_box_segment_hits(flat, walls, k, m, tol)]] = True
    return hit.reshape(shape)


def robot_wall_contacts(
    poses: np.ndarray,
    footprints: Sequence[Footprint],
    walls: np.ndarray,
    wall_index: WallGrid | None = None,
) -> set[int]:
    """Indices of robots whose footprint rectangle intersects any wall segment.

    ``poses`` (N, 3) map frame (m, m, rad); ``walls`` (M, 4) segments ``x1, y1, x2, y2`` (m). Pass a
    :class:`WallGrid` built once from ``walls`` as ``wall_index`` for large maps.
    """
    boxes = oriented_boxes(np.asarray(poses, dtype=float), footprints)
    return {int(i) for i in np.flatnonzero(boxes_hit_walls(boxes, walls, wall_index))}
