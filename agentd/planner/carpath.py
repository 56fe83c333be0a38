"""A curvature-bounded path for a robot that cannot turn in place (a car), through a tight gap.

The local planner's arcs look one constant-curvature arc ahead, and pure pursuit steers toward a
carrot on the navigation graph's plan. A car (F1/10: a 0.6 m turning radius) that must thread a
0.5 m gap and then turn beside cars already parked behind it needs manoeuvres no single arc shows:
swing wide first to enter the gap lined up, back up where it came too close, start the turn the
moment its body is through. So near a tight gap a car searches such a path (a small hybrid A*)
and follows it: forward stretches with pure pursuit through the usual arcs and speed controller,
backing stretches slowly with pure pursuit in reverse.

The search (all in the map frame, metres and radians):

* **obstacles**: wall points and the outlines of the robots standing still, rasterized on a
  ``RES`` m grid over a window around start and goal; the clearance of every cell is its
  Euclidean distance transform (scipy.ndimage);
* **the body**: ``CIRCLES`` discs along the footprint's length that together cover its rectangle
  inflated by the obstacle margin and ``TRACK_SLACK`` (pure pursuit does not follow the path
  exactly); a pose is free when every disc's centre has at least the discs' radius of clearance;
* **motion primitives**: arcs ``STEP`` m long at curvatures ``CURV_SHARES`` × the robot's limit
  (less ``CURV_SLACK``, which pure pursuit needs to follow the path), checked every ``CHECK`` m;
  in one gear each primitive's curvature is its predecessor's or a neighbour of it in
  ``CURV_SHARES`` (the steering servo's rate: a car cannot swing from full left to full right in
  0.2 m), the first one's a neighbour of ``start_curvature``;
* **gears**: a primitive may also back up (``REVERSE_FACTOR`` × its length in cost); changing gear
  costs ``GEAR_COST`` and frees the steering (the servo turns while the car stands);
* **cost**: length, plus ``TURN_COST`` per metre driven on a curve and ``SWITCH_COST`` per change
  of curvature; **heuristic**: the obstacle-aware distance on a ``CELL`` m grid (Dijkstra from the
  goal over the cells the body's discs fit in);
* **goal**: within ``tol`` m of the goal point, any heading. States are merged on a ``CELL`` m,
  ``HEADING_BINS``-per-turn lattice (and by curvature and gear); at most ``max_expansions``
  states are expanded (None when no path is found within them).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from agentd.core.geometry import to_map

RES = 0.02  # m: clearance grid resolution
CELL = 0.1  # m: the lattice on which search states are merged
HEADING_BINS = 48  # headings per turn on that lattice (7.5°)
STEP = 0.2  # m: length of one motion primitive
CHECK = 0.05  # m: spacing of the collision checks along a primitive
CURV_SHARES = (-1.0, -0.5, 0.0, 0.5, 1.0)  # primitive curvatures, as shares of the usable limit
CURV_SLACK = 0.9  # the usable curvature limit is this share of the robot's
TURN_COST = 0.1  # extra cost per metre of curve
SWITCH_COST = 0.05  # extra cost per change of curvature
REVERSE_FACTOR = 2.0  # a metre backing costs this many metres forward
GEAR_COST = 0.5  # m: the cost of stopping to change gear (a cusp)
MAX_EXPANSIONS = 1000  # states a search may expand before it gives up
DISC = 0.05  # m: radius of the discs that cover the footprint
WINDOW_PAD = 1.5  # m: the search window extends this far beyond start and goal
RELAX_LEN = 0.4  # m: how far a car starting within its margin may stay within it
TRACK_SLACK = 0.0  # m: searched paths keep this much beyond the margin, for tracking errors

#: a search node: (x, y, θ, cost so far, parent index, curvature index, gear)
_Node = tuple[float, float, float, float, int, int, int]


@dataclass(frozen=True, eq=False)  # holds an array: compared (and hashed) by identity
class CarPath:
    """A searched path (map frame): poses (K, 5) ``x, y, θ, gear, curvature`` every ``STEP`` m of
    travel from the start, ``gear`` +1 where the car drives forward into that pose and −1 where it
    backs into it, ``curvature`` (1/m, dθ per metre of forward travel) of the arc into it (the
    start pose carries its successor's); and the goal it was searched for (m)."""

    poses: np.ndarray
    goal: tuple[float, float]

    @property
    def cusps(self) -> int:
        """How many times the path changes gear."""
        return int(np.count_nonzero(np.diff(self.poses[:, 3]) != 0))

    def segment_end(self, k: int) -> int:
        """The index of the last pose of the one-gear stretch that leaves pose ``k``: a cusp, where
        the car stops and changes gear, or the path's end."""
        gear = self.poses[:, 3]
        last = len(gear) - 1
        k = min(max(k, 0), last)
        if k == last:
            return last
        change = np.flatnonzero(gear[k + 1 :] != gear[k + 1])
        return int(k + change[0]) if change.size else last

    def segment_start(self, k: int) -> int:
        """The index of the first pose of the one-gear stretch that leaves pose ``k``."""
        gear = self.poses[:, 3]
        k = min(max(k, 0), len(gear) - 2)
        if k < 0:
            return 0
        before = np.flatnonzero(gear[1 : k + 2] != gear[k + 1])
        return int(before[-1] + 1) if before.size else 0

    def gear(self, k: int) -> int:
        """The gear (+1 forward, −1 reverse) of the motion out of pose ``k``."""
        return int(self.poses[min(max(k, 0) + 1, len(self.poses) - 1), 3])

    def track(self, pos: np.ndarray, k: int) -> tuple[int, float]:
        """The pose nearest ``pos`` (m) at or after ``k`` on the one-gear stretch leaving ``k``,
        and its distance (m): progress along the path never goes back, nor past a cusp."""
        end = self.segment_end(k)
        d = np.hypot(*(self.poses[k : end + 1, :2] - pos).T)
        j = int(np.argmin(d))
        return k + j, float(d[j])

    def reference(self, k: int) -> tuple[np.ndarray, float, float]:
        """Where the car should be on the motion out of pose ``k``: that pose's (x, y) (m), its
        heading θ (rad) and the curvature (1/m) of the arc out of it."""
        nxt = min(max(k, 0) + 1, len(self.poses) - 1)
        return self.poses[k, :2].copy(), float(self.poses[k, 2]), float(self.poses[nxt, 4])

    def carrot(self, k: int, lookahead: float) -> np.ndarray:
        """The point ``lookahead`` m beyond pose ``k`` on the stretch leaving it (at most its end)."""
        end = self.segment_end(k)
        xy = self.poses[k : end + 1, :2]
        if len(xy) < 2:
            return xy[-1].copy()
        run = np.cumsum(np.hypot(*np.diff(xy, axis=0).T))
        j = int(np.searchsorted(run, lookahead))
        return xy[min(j + 1, len(xy) - 1)].copy()

    def left(self, k: int) -> float:
        """Path length (m) from pose ``k`` to the end of the stretch leaving it."""
        end = self.segment_end(k)
        return float(np.sum(np.hypot(*np.diff(self.poses[k : end + 1, :2], axis=0).T)))


def body_discs(front: float, rear: float, half_width: float, margin: float, rho: float = DISC) -> np.ndarray:
    """Centres (D, 2) in the body frame (m) of discs of radius ``rho`` whose union covers the
    rectangle x ∈ [rear − margin, front + margin], |y| ≤ half_width + margin (the body inflated by
    ``margin``, corners included) and reaches at most 0.3·``rho`` beyond it: a grid of centres
    spaced ≤ ``rho``·√2 over that rectangle shrunk by ``rho``/√2."""
    inset = rho / math.sqrt(2.0)
    lo_x, hi_x = rear - margin + inset, front + margin - inset
    w = max(half_width + margin - inset, 0.0)
    nx = max(2, math.ceil((hi_x - lo_x) / (rho * math.sqrt(2.0))) + 1)
    ny = max(2, math.ceil(2.0 * w / (rho * math.sqrt(2.0))) + 1)
    gx, gy = np.meshgrid(np.linspace(lo_x, hi_x, nx), np.linspace(-w, w, ny), indexing="ij")
    return np.column_stack((gx.ravel(), gy.ravel()))


class ClearanceGrid:
    """Distance (m) from every cell of a window to the nearest obstacle point (map frame)."""

    def __init__(self, points: np.ndarray, lo: np.ndarray, hi: np.ndarray, res: float = RES) -> None:
        self.res = res
        self.lo = np.asarray(lo, dtype=float)
        shape = np.maximum(np.ceil((np.asarray(hi) - self.lo) / res).astype(int) + 1, 2)
        self.shape = (int(shape[0]), int(shape[1]))
        free = np.ones(self.shape, dtype=bool)
        if len(points):
            ij = np.floor((points - self.lo) / res + 0.5).astype(int)
            keep = (ij[:, 0] >= 0) & (ij[:, 0] < self.shape[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < self.shape[1])
            free[ij[keep, 0], ij[keep, 1]] = False
        if free.all():
            self.dist = np.full(self.shape, np.inf)
        else:
            self.dist = ndimage.distance_transform_edt(free) * res

        # the lookup copy: its outermost cells blocked, so that points outside the window,
        # clipped onto them, are never free (the search stays inside the window)
        self._blocked_edge = self.dist.copy()
        self._blocked_edge[0, :] = self._blocked_edge[-1, :] = 0.0
        self._blocked_edge[:, 0] = self._blocked_edge[:, -1] = 0.0

    def at(self, xy: np.ndarray) -> np.ndarray:
        """Clearance (m) at points (..., 2) of the nearest cell; 0 outside the window."""
        dist = self._blocked_edge
        i = np.floor((xy[..., 0] - self.lo[0]) / self.res + 0.5).astype(np.intp)
        j = np.floor((xy[..., 1] - self.lo[1]) / self.res + 0.5).astype(np.intp)
        return dist[
            np.minimum(np.maximum(i, 0), dist.shape[0] - 1), np.minimum(np.maximum(j, 0), dist.shape[1] - 1)
        ]


def _heuristic(grid: ClearanceGrid, goal: np.ndarray, radius: float) -> tuple[np.ndarray, float]:
    """Obstacle-aware distance (m) to ``goal`` on the ``CELL`` lattice over cells where a disc of
    ``radius`` fits (8-connected Dijkstra), and the lattice's spacing; unreachable cells are inf."""
    step = max(1, round(CELL / grid.res))
    # a lattice point stands for the cell around it: a disc fits somewhere in the cell if it fits
    # at the point relaxed by half the cell's diagonal (so a gap narrower than a cell stays open)
    free = grid.dist[::step, ::step] >= radius - grid.res * step / math.sqrt(2)
    cell = grid.res * step
    ni, nj = free.shape
    goal_ij = np.floor((goal - grid.lo) / cell + 0.5).astype(int)
    g = int(min(max(goal_ij[0], 0), ni - 1)) * nj + int(min(max(goal_ij[1], 0), nj - 1))
    # the 8-connected lattice over the free cells (and from the goal's cell, free or not)
    node = np.arange(ni * nj).reshape(ni, nj)
    usable = free.copy().ravel()
    usable[g] = True
    usable = usable.reshape(ni, nj)
    rows, cols, weights = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = node[max(0, -di) : ni - max(0, di), max(0, -dj) : nj - max(0, dj)]
        b = node[max(0, di) : ni + min(0, di) or None, max(0, dj) : nj + min(0, dj) or None]
        ok = usable.ravel()[a] & usable.ravel()[b] & (free.ravel()[a] | free.ravel()[b])
        rows.append(a[ok])
        cols.append(b[ok])
        weights.append(np.full(int(ok.sum()), cell * math.hypot(di, dj)))
    graph = csr_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(ni * nj,) * 2
    )
    h = dijkstra(graph, directed=False, indices=g).reshape(ni, nj)
    return h, cell


def _advance(x: float, y: float, th: float, curv: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses (len(curv), len(s), 3) after driving s m (negative: backing) on each curvature."""
    c = curv[:, None]
    th2 = th + c * s[None, :]
    straight = np.abs(c) < 1e-9
    safe = np.where(straight, 1.0, c)
    dx = np.where(straight, s * math.cos(th), (np.sin(th2) - math.sin(th)) / safe)
    dy = np.where(straight, s * math.sin(th), -(np.cos(th2) - math.cos(th)) / safe)
    return np.stack((x + dx, y + dy, th2), axis=-1)


def plan_car_path(
    start: tuple[float, float, float],
    goal: tuple[float, float],
    tol: float,
    obstacles: np.ndarray,
    front: float,
    rear: float,
    half_width: float,
    margin: float,
    max_curvature: float,
    start_curvature: float = 0.0,
    start_gear: int = 1,
    reverse: bool = True,
    max_expansions: int = MAX_EXPANSIONS,
) -> CarPath | None:
    """A curvature-bounded path from ``start`` (x, y, θ) to within ``tol`` m of ``goal`` that keeps
    the body (``front``/``rear``/``half_width`` about the reference point, m) ``margin`` m from
    every obstacle point (N, 2), driving forward and (with ``reverse``) backing where that costs
    less; None when there is none within ``max_expansions``. ``start_curvature`` (1/m) and
    ``start_gear`` (+1/−1) are what the car drives now."""
    sx, sy, sth = start
    goal_xy = np.asarray(goal, dtype=float)
    inflated = body_discs(front, rear, half_width, margin + TRACK_SLACK)
    bare = body_discs(front, rear, half_width, 0.0)
    ends = np.array([[sx, sy], goal_xy])
    lo, hi = ends.min(axis=0) - WINDOW_PAD, ends.max(axis=0) + WINDOW_PAD
    if len(obstacles):
        keep = np.all((obstacles >= lo - 1.0) & (obstacles <= hi + 1.0), axis=1)
        obstacles = obstacles[keep]
    grid = ClearanceGrid(obstacles, lo, hi)

    def slack(x: float, y: float, th: float, discs: np.ndarray) -> float:
        """The least clearance (m) of the discs at pose (x, y, θ) beyond their radius (< 0: the
        covered rectangle reaches an obstacle)."""
        return float(np.min(grid.at(to_map(discs, x, y, th)))) - DISC

    # a start within the margin (beside a jamb) may, for its first ``RELAX_LEN`` m, go as deep into
    # the margin as it is, no deeper, with its bare body clear (as the arcs judge the margin), or
    # the car could never leave it
    floor0 = min(slack(sx, sy, sth, inflated), 0.0)
    relax = floor0 < 0.0
    h, hcell = _heuristic(grid, goal_xy, (half_width if relax else half_width + margin + TRACK_SLACK))

    def heur(x: float, y: float) -> float:
        i = math.floor((x - grid.lo[0]) / hcell + 0.5)
        j = math.floor((y - grid.lo[1]) / hcell + 0.5)
        if 0 <= i < h.shape[0] and 0 <= j < h.shape[1] and math.isfinite(h[i, j]):
            return max(float(h[i, j]) - tol, 0.0)
        return math.inf

    curvs = np.array(CURV_SHARES) * CURV_SLACK * max_curvature
    n_c = len(curvs)
    straight = n_c // 2
    n_checks = max(1, round(STEP / CHECK))
    s = np.linspace(STEP / n_checks, STEP, n_checks)
    # every primitive (gear g ∈ {+1, −1} at index (1 − g) // 2, curvature c) from (0, 0, 0): its
    # samples' poses (2, C, S, 3) and their discs' centres (2, C, S·D, 2), turned and moved to
    # each expanded state at once below
    prim = np.stack([_advance(0.0, 0.0, 0.0, curvs, g * s) for g in (1, -1)])
    ca, sa = np.cos(prim[..., 2])[..., None], np.sin(prim[..., 2])[..., None]

    def placed(discs: np.ndarray) -> np.ndarray:
        """The discs' centres along every primitive, (2, C, S·D, 2) from (0, 0, 0)."""
        px = prim[..., 0, None] + ca * discs[:, 0] - sa * discs[:, 1]
        py = prim[..., 1, None] + sa * discs[:, 0] + ca * discs[:, 1]
        return np.stack((px, py), axis=-1).reshape(2, n_c, -1, 2)

    discs, discs_bare = placed(inflated), placed(bare)
    bins = HEADING_BINS / (2 * math.pi)

    def key(x: float, y: float, th: float, c: int, gear: int) -> tuple[int, int, int, int, int]:
        return (round(x / CELL), round(y / CELL), round(th * bins) % HEADING_BINS, c, gear)

    h0 = heur(sx, sy)
    if not math.isfinite(h0):
        return None
    c0 = int(np.argmin(np.abs(curvs - start_curvature)))
    g0 = 1 if start_gear >= 0 else -1
    nodes: list[_Node] = [(sx, sy, sth, 0.0, -1, c0, g0)]
    depth = [0]
    heap: list[tuple[float, int]] = [(h0, 0)]
    best_g: dict[tuple[int, int, int, int, int], float] = {key(sx, sy, sth, c0, g0): 0.0}
    expansions = 0
    while heap and expansions < max_expansions:
        _, n = heapq.heappop(heap)
        x, y, th, g, _, ci, gi = nodes[n]
        if math.hypot(x - goal_xy[0], y - goal_xy[1]) <= tol:
            return CarPath(_trace(nodes, n, curvs), (float(goal_xy[0]), float(goal_xy[1])))
        if best_g.get(key(x, y, th, ci, gi), math.inf) < g - 1e-9:
            continue
        expansions += 1
        # on in the same gear, steering by at most one step; or stop, change gear, steer freely
        same = range(max(ci - 1, 0), min(ci + 2, n_c))
        moves = [(gi, c) for c in same] + ([(-gi, c) for c in range(n_c)] if reverse else [])
        gidx = np.array([(1 - gm) // 2 for gm, _ in moves])
        cidx = np.array([c for _, c in moves])
        cos_t, sin_t = math.cos(th), math.sin(th)

        if relax and depth[n] * STEP < RELAX_LEN:
            ok = (_clearance(grid, discs[gidx, cidx], x, y, cos_t, sin_t) >= DISC + floor0 - 1e-3) & (
                _clearance(grid, discs_bare[gidx, cidx], x, y, cos_t, sin_t) >= DISC
            )
        else:
            ok = _clearance(grid, discs[gidx, cidx], x, y, cos_t, sin_t) >= DISC
        ends = prim[gidx, cidx, -1].tolist()  # (M, 3)
        for m in np.flatnonzero(ok).tolist():
            gear, c = moves[m]
            ex, ey, eth = ends[m]
            nx = x + cos_t * ex - sin_t * ey
            ny = y + sin_t * ex + cos_t * ey
            nth = th + eth
            base = STEP * (1.0 if gear > 0 else REVERSE_FACTOR) + (GEAR_COST if gear != gi else 0.0)
            ng = g + base + (TURN_COST * STEP if c != straight else 0.0) + (SWITCH_COST if c != ci else 0.0)
            nk = key(nx, ny, nth, c, gear)
            if ng >= best_g.get(nk, math.inf):
                continue
            hv = heur(nx, ny)
            if not math.isfinite(hv):
                continue
            best_g[nk] = ng
            nodes.append((nx, ny, nth, ng, n, c, gear))
            depth.append(depth[n] + 1)
            heapq.heappush(heap, (ng + hv, len(nodes) - 1))
    return None


def _clearance(
    grid: ClearanceGrid, d: np.ndarray, x: float, y: float, cos_t: float, sin_t: float
) -> np.ndarray:
    """The least clearance (M,) of disc centres (M, K, 2) given in the frame of the pose (x, y)
    whose heading has cosine and sine ``cos_t``, ``sin_t``."""
    wx = x + cos_t * d[..., 0] - sin_t * d[..., 1]
    wy = y + sin_t * d[..., 0] + cos_t * d[..., 1]
    return grid.at(np.stack((wx, wy), axis=-1)).min(axis=1)


def _trace(nodes: list[_Node], n: int, curvs: np.ndarray) -> np.ndarray:
    """The poses (K, 5) from the start to node ``n``."""
    out = []
    while n >= 0:
        x, y, th, _, parent, c, gear = nodes[n]
        out.append((x, y, th, float(gear), float(curvs[c])))
        n = parent
    path = np.array(out[::-1])
    if len(path) > 1:
        path[0, 3:] = path[1, 3:]
    return path


def path_clear(
    path: CarPath,
    k: int,
    obstacles: np.ndarray,
    front: float,
    rear: float,
    half_width: float,
    margin: float,
) -> bool:
    """True if the body inflated by ``margin`` (m) keeps clear of every obstacle point (N, 2) at
    the poses of ``path`` from index ``k`` on (the check a car repeats while it follows a path,
    against the robots that have stopped on it since; exact distances, no grid)."""
    poses = path.poses[k:]
    if len(obstacles) == 0 or len(poses) == 0:
        return True
    discs = body_discs(front, rear, half_width, margin)
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    cx = poses[:, 0, None] + c * discs[:, 0] - s * discs[:, 1]
    cy = poses[:, 1, None] + s * discs[:, 0] + c * discs[:, 1]
    centres = np.column_stack((cx.ravel(), cy.ravel()))
    lo, hi = centres.min(axis=0) - DISC, centres.max(axis=0) + DISC
    near = obstacles[np.all((obstacles >= lo) & (obstacles <= hi), axis=1)]
    if len(near) == 0:
        return True
    d2 = ((centres[:, None, :] - near[None, :, :]) ** 2).sum(axis=-1)
    return bool(d2.min() >= DISC * DISC)
