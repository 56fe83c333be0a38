"""Navigation graphs (UT AMRL's ``.navigation.json`` V2 and legacy ``.navigation.txt`` V1) and the
global planner over them.

All coordinates are metres in the map frame. Edges are undirected.

* **V2 JSON**: ``{"nodes": [{"id": int, "loc": {"x": f, "y": f}}, ...], "edges": [{"s0_id": int,
  "s1_id": int, "max_speed": f, "max_clearance": f, "has_door": bool, "has_stairs": bool, ...}]}``.
  Node ids must be a permutation of 0..N−1 (nodes are stored indexed by id). Missing optional edge
  fields get graph_navigation's defaults (``max_speed`` 50 m/s, ``max_clearance`` 1 m, flags False).
* **V1 text**: one node a line, ``id, x, y, num_neighbors, n1, n2, ...``; the edges come from the
  neighbour lists (each undirected edge once) with the default speed and clearance.

Self-loops are dropped, and an edge listed more than once (either direction) is kept once, with the
attributes of its first listing. Isolated nodes are allowed (SocialGym's door graph has many).

The global plan (:meth:`NavGraph.plan`) follows graph_navigation: start and goal are projected onto
their nearest edges, each edge is split at the projection by a temporary node, and A* (Euclidean edge
costs and heuristic) runs between the temporary nodes on a private copy of the graph.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np

from agentd.world.errors import MapError, NoPathError, json_float

#: graph_navigation's defaults for edge fields a file leaves out.
DEFAULT_MAX_SPEED = 50.0  # m/s
DEFAULT_MAX_CLEARANCE = 1.0  # m

_START = "start"
_GOAL = "goal"
_DUP_TOL = 1e-9  # m: consecutive plan points closer than this are merged


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _as_point(xy: Any, what: str) -> np.ndarray:
    p = np.asarray(xy, dtype=np.float64).reshape(-1)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{what} must be a finite (x, y) point in metres, got {xy!r}")
    return p


@dataclass(frozen=True, eq=False)
class NavGraph:
    """An immutable undirected navigation graph in the map frame (metres).

    Attributes:
        nodes: ``(N, 2)`` float64 node positions; row ``i`` is node id ``i``.
        edges: ``(E, 2)`` int64 node-id pairs, one row per undirected edge (no self-loops, no repeats).
        edge_max_speed: ``(E,)`` speed limit per edge (m/s).
        edge_max_clearance: ``(E,)`` clearance per edge (m), as stored in the file.
        edge_has_stairs: ``(E,)`` bool.
        edge_has_door: ``(E,)`` bool.
        source: file the graph was loaded from (for error messages), or ``None``.
        graph: frozen ``networkx.Graph`` over node ids with edge attributes ``weight`` (Euclidean
            length, m), ``index`` (row in ``edges``), ``max_speed``, ``max_clearance``,
            ``has_stairs``, ``has_door``. Built at construction; never mutated.

    All arrays are read-only copies. Equality is identity (``eq=False``).
    """

    nodes: np.ndarray
    edges: np.ndarray
    edge_max_speed: np.ndarray
    edge_max_clearance: np.ndarray
    edge_has_stairs: np.ndarray
    edge_has_door: np.ndarray
    source: str | None = None
    graph: nx.Graph = field(init=False, repr=False)
    _seg_a: np.ndarray = field(init=False, repr=False)
    _seg_d: np.ndarray = field(init=False, repr=False)
    _seg_len2: np.ndarray = field(init=False, repr=False)
    _no_stairs_graph: nx.Graph = field(init=False, repr=False)

    def __post_init__(self) -> None:
        src = self.source
        nodes = np.array(self.nodes, dtype=np.float64, copy=True).reshape(-1, 2)
        edges = np.array(self.edges, dtype=np.int64, copy=True).reshape(-1, 2)
        n, e = len(nodes), len(edges)
        if n == 0:
            raise MapError(src, "navigation graph has no nodes")
        if not np.all(np.isfinite(nodes)):
            raise MapError(src, "navigation graph has non-finite node coordinates")

        def per_edge(name: str, values: Any, dtype: type) -> np.ndarray:
            arr = np.array(values, dtype=dtype, copy=True).reshape(-1)
            if arr.shape != (e,):
                raise MapError(src, f"{name} has {arr.size} entries for {e} edges")
            return _readonly(arr)

        speed = per_edge("edge_max_speed", self.edge_max_speed, np.float64)
        clearance = per_edge("edge_max_clearance", self.edge_max_clearance, np.float64)
        stairs = per_edge("edge_has_stairs", self.edge_has_stairs, np.bool_)
        door = per_edge("edge_has_door", self.edge_has_door, np.bool_)
        if e:
            if edges.min() < 0 or edges.max() >= n:
                bad = int(np.flatnonzero((edges < 0).any(axis=1) | (edges >= n).any(axis=1))[0])
                raise MapError(src, f"edge {bad} refers to node {edges[bad].tolist()} outside 0..{n - 1}")
            if np.any(edges[:, 0] == edges[:, 1]):
                raise MapError(
                    src, f"edge {int(np.flatnonzero(edges[:, 0] == edges[:, 1])[0])} is a self-loop"
                )
            key = np.sort(edges, axis=1)
            _, first = np.unique(key, axis=0, return_index=True)
            if len(first) != e:
                dup = sorted(set(range(e)) - set(first.tolist()))[0]
                raise MapError(src, f"edge {dup} ({edges[dup].tolist()}) is listed twice")
            if not np.all(np.isfinite(speed)) or np.any(speed <= 0):
                raise MapError(src, "edge_max_speed must be finite and > 0")

        a = nodes[edges[:, 0]] if e else np.zeros((0, 2))
        d = (nodes[edges[:, 1]] - a) if e else np.zeros((0, 2))
        len2 = np.einsum("ij,ij->i", d, d)

        g = nx.Graph()
        g.add_nodes_from(range(n))
        for i, (u, v) in enumerate(edges.tolist()):
            g.add_edge(
                u,
                v,
                weight=math.sqrt(float(len2[i])),
                index=i,
                max_speed=float(speed[i]),
                max_clearance=float(clearance[i]),
                has_stairs=bool(stairs[i]),
                has_door=bool(door[i]),
            )
        nx.freeze(g)
        if stairs.any():
            ns = nx.Graph()
            ns.add_nodes_from(g.nodes)
            ns.add_edges_from((u, v, dd) for u, v, dd in g.edges(data=True) if not dd["has_stairs"])
            nx.freeze(ns)
        else:
            ns = g

        s = object.__setattr__
        s(self, "nodes", _readonly(nodes))
        s(self, "edges", _readonly(edges))
        s(self, "edge_max_speed", speed)
        s(self, "edge_max_clearance", clearance)
        s(self, "edge_has_stairs", stairs)
        s(self, "edge_has_door", door)
        s(self, "graph", g)
        s(self, "_seg_a", _readonly(a))
        s(self, "_seg_d", _readonly(d))
        s(self, "_seg_len2", _readonly(len2))
        s(self, "_no_stairs_graph", ns)

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_arrays(
        cls,
        nodes: Any,
        edges: Any,
        *,
        max_speed: Any = None,
        max_clearance: Any = None,
        has_stairs: Any = None,
        has_door: Any = None,
        source: str | Path | None = None,
    ) -> NavGraph:
        """Build a graph from node positions ``(N, 2)`` (m) and edges ``(E, 2)``; omitted per-edge
        attributes get the defaults (50 m/s, 1 m, no stairs, no door)."""
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        k = len(e)
        return cls(
            nodes=np.asarray(nodes, dtype=np.float64),
            edges=e,
            edge_max_speed=np.full(k, DEFAULT_MAX_SPEED) if max_speed is None else max_speed,
            edge_max_clearance=np.full(k, DEFAULT_MAX_CLEARANCE) if max_clearance is None else max_clearance,
            edge_has_stairs=np.zeros(k, bool) if has_stairs is None else has_stairs,
            edge_has_door=np.zeros(k, bool) if has_door is None else has_door,
            source=None if source is None else str(source),
        )

    # ------------------------------------------------------------------ properties
    @property
    def num_nodes(self) -> int:
        return len(self.nodes)

    @property
    def num_edges(self) -> int:
        return len(self.edges)

    @property
    def edge_lengths(self) -> np.ndarray:
        """``(E,)`` Euclidean edge lengths (m)."""
        return np.sqrt(self._seg_len2)

    @property
    def degrees(self) -> np.ndarray:
        """``(N,)`` int degree of every node."""
        return np.bincount(self.edges.reshape(-1), minlength=self.num_nodes)

    def edge_segments(self) -> np.ndarray:
        """``(E, 4)`` edges as segments ``x1, y1, x2, y2`` (m, map frame)."""
        return np.hstack([self._seg_a, self._seg_a + self._seg_d])

    # ------------------------------------------------------------------ projection
    def _nearest_node(self, p: np.ndarray) -> int:
        diff = self.nodes - p
        return int(np.argmin(np.einsum("ij,ij->i", diff, diff)))

    def _project(self, p: np.ndarray, mask: np.ndarray | None) -> tuple[int, np.ndarray, float]:
        a, d, len2 = self._seg_a, self._seg_d, self._seg_len2
        rel = p - a
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(len2 > 0, (rel[:, 0] * d[:, 0] + rel[:, 1] * d[:, 1]) / len2, 0.0)
        t = np.clip(t, 0.0, 1.0)
        q = a + t[:, None] * d
        diff = q - p
        dist2 = np.einsum("ij,ij->i", diff, diff)
        if mask is not None:
            dist2 = np.where(mask, dist2, np.inf)
        i = int(np.argmin(dist2))
        return i, q[i].copy(), float(t[i])

    def project(self, xy: Any) -> tuple[int, np.ndarray, float]:
        """Nearest point on the graph to ``xy`` (m, map frame).

        Returns:
            ``(edge_index, point, t)``: the nearest edge's row in :attr:`edges` (lowest index on
            ties), the nearest point on it (``(2,)``, m) and its parameter ``t`` in [0, 1] from
            ``edges[i, 0]`` to ``edges[i, 1]``. A graph without edges returns ``(-1, nearest node, 0.0)``.
        """
        p = _as_point(xy, "xy")
        if self.num_edges == 0:
            return -1, self.nodes[self._nearest_node(p)].copy(), 0.0
        return self._project(p, None)

    def project_many(self, xy: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorized :meth:`project` for ``(K, 2)`` points: ``(edge_index (K,), points (K, 2), t (K,))``."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        k = len(pts)
        if self.num_edges == 0:
            diff = pts[:, None, :] - self.nodes[None, :, :]
            idx = np.argmin(np.einsum("kni,kni->kn", diff, diff), axis=1)
            return np.full(k, -1, np.int64), self.nodes[idx].copy(), np.zeros(k)
        a, d, len2 = self._seg_a, self._seg_d, self._seg_len2
        rel = pts[:, None, :] - a[None, :, :]  # (K, E, 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(len2 > 0, np.einsum("kei,ei->ke", rel, d) / len2, 0.0)
        t = np.clip(t, 0.0, 1.0)
        q = a[None, :, :] + t[:, :, None] * d[None, :, :]
        diff = q - pts[:, None, :]
        i = np.argmin(np.einsum("kei,kei->ke", diff, diff), axis=1)
        rows = np.arange(k)
        return i.astype(np.int64), q[rows, i].copy(), t[rows, i].copy()

    def max_speed_near(self, xy: Any) -> float:
        """Speed limit (m/s) of the edge nearest ``xy`` (m); :data:`DEFAULT_MAX_SPEED` without edges."""
        i, _, _ = self.project(xy)
        return DEFAULT_MAX_SPEED if i < 0 else float(self.edge_max_speed[i])

    # ------------------------------------------------------------------ planning
    def plan(self, start_xy: Any, goal_xy: Any, avoid_stairs: bool = True) -> np.ndarray:
        """Global plan from ``start_xy`` to ``goal_xy`` (m, map frame) along the graph.

        Start and goal are projected onto their nearest (non-stairs when ``avoid_stairs``) edges; if
        both land on the same edge the plan goes along it directly, otherwise A* runs from the start's
        projection to the goal's over the graph with both edges split at the projections.

        Returns:
            ``(K, 2)`` polyline: ``start_xy``, its projection, the graph nodes passed, the goal's
            projection, ``goal_xy``; consecutive duplicate points removed.

        Raises:
            NoPathError: start and goal lie on parts of the graph that are not connected.
            ValueError: a point is not finite.
        """
        s = _as_point(start_xy, "start_xy")
        gxy = _as_point(goal_xy, "goal_xy")
        use_mask = avoid_stairs and bool(self.edge_has_stairs.any())
        mask = ~self.edge_has_stairs if use_mask else None
        base = self._no_stairs_graph if use_mask else self.graph
        note = " (stairs edges avoided)" if use_mask else ""

        if self.num_edges == 0 or (mask is not None and not mask.any()):
            ns, ng = self._nearest_node(s), self._nearest_node(gxy)
            if ns != ng:
                raise NoPathError(
                    self.source,
                    f"no route from ({s[0]:.3f}, {s[1]:.3f}) to ({gxy[0]:.3f}, {gxy[1]:.3f}): the graph has "
                    f"no usable edges{note} and the nearest nodes differ ({ns} vs {ng})",
                )
            return _dedup([s, self.nodes[ns], gxy])

        es, ps, _ = self._project(s, mask)
        eg, pg, _ = self._project(gxy, mask)
        if es == eg:
            return _dedup([s, ps, pg, gxy])

        g = nx.Graph(base)  # private, mutable copy; self.graph stays untouched
        pos: dict[Any, tuple[float, float]] = {
            _START: (float(ps[0]), float(ps[1])),
            _GOAL: (float(pg[0]), float(pg[1])),
        }
        for tmp, ei, pt in ((_START, es, ps), (_GOAL, eg, pg)):
            u, v = (int(x) for x in self.edges[ei])
            g.remove_edge(u, v)
            g.add_edge(tmp, u, weight=float(np.hypot(*(pt - self.nodes[u]))))
            g.add_edge(tmp, v, weight=float(np.hypot(*(pt - self.nodes[v]))))
        node_xy = self.nodes

        def xy_of(n: Any) -> tuple[float, float]:
            if isinstance(n, str):
                return pos[n]
            return float(node_xy[n, 0]), float(node_xy[n, 1])

        def heuristic(a: Any, b: Any) -> float:
            (ax, ay), (bx, by) = xy_of(a), xy_of(b)
            return math.hypot(ax - bx, ay - by)

        try:
            route = nx.astar_path(g, _START, _GOAL, heuristic=heuristic, weight="weight")
        except nx.NetworkXNoPath:
            su, sv = self.edges[es].tolist()
            gu, gv = self.edges[eg].tolist()
            raise NoPathError(
                self.source,
                f"no route from ({s[0]:.3f}, {s[1]:.3f}) to ({gxy[0]:.3f}, {gxy[1]:.3f}): "
                f"the start's nearest edge {es} ({su}-{sv}) and the goal's nearest edge {eg} ({gu}-{gv}) "
                f"lie in disconnected parts of the navigation graph{note}",
            ) from None
        pts = [s, *(np.asarray(xy_of(n)) for n in route), gxy]
        return _dedup(pts)


def _dedup(points: list[np.ndarray]) -> np.ndarray:
    """Merge consecutive points closer than ``_DUP_TOL`` (m), keeping the first point and the last
    point exactly: the result starts at ``points[0]`` and ends at ``points[-1]`` (a single point when
    they are identical)."""
    out: list[np.ndarray] = [np.asarray(points[0], dtype=np.float64)]
    for q in points[1:]:
        q = np.asarray(q, dtype=np.float64)
        if math.hypot(q[0] - out[-1][0], q[1] - out[-1][1]) > _DUP_TOL:
            out.append(q)
        elif len(out) > 1:
            out[-1] = q  # keep the later of two near-equal points, so the goal survives exactly
    last = np.asarray(points[-1], dtype=np.float64)
    if len(out) == 1 and not np.array_equal(out[0], last):
        out.append(last)
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


# ---------------------------------------------------------------------- loading
def _json_int(path: Path, value: Any, where: str) -> int:
    if isinstance(value, bool):
        raise MapError(path, f"{where}: expected an integer, got {value!r}")
    if isinstance(value, int):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    raise MapError(path, f"{where}: expected an integer, got {value!r}")


def _json_float(path: Path, value: Any, where: str) -> float:
    return json_float(path, value, where)


def _json_bool(path: Path, value: Any, where: str) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    raise MapError(path, f"{where}: expected true/false, got {value!r}")


def _check_ids(path: Path, ids: list[int], where: list[str]) -> np.ndarray:
    """Return the permutation that orders nodes by id; ids must be exactly 0..N-1."""
    n = len(ids)
    seen: dict[int, str] = {}
    for i, w in zip(ids, where, strict=True):
        if not 0 <= i < n:
            raise MapError(path, f"{w}: node id {i} outside 0..{n - 1} (ids must run 0..N-1)")
        if i in seen:
            raise MapError(path, f"{w}: duplicate node id {i} (also at {seen[i]}; ids must run 0..N-1)")
        seen[i] = w
    return np.argsort(np.asarray(ids, dtype=np.int64), kind="stable")


def _load_v2(path: Path, text: str) -> NavGraph:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MapError(path, f"invalid JSON: {exc.msg} (column {exc.colno})", exc.lineno) from None
    if not isinstance(data, dict):
        raise MapError(path, f"expected a JSON object with 'nodes' and 'edges', got {type(data).__name__}")
    for key in ("nodes", "edges"):
        if not isinstance(data.get(key), list):
            raise MapError(path, f"missing or non-list {key!r}")
    ids: list[int] = []
    where: list[str] = []
    locs: list[tuple[float, float]] = []
    for k, node in enumerate(data["nodes"]):
        w = f"node {k}"
        if not isinstance(node, dict) or "id" not in node:
            raise MapError(path, f"{w}: expected an object with 'id' and 'loc', got {node!r}")
        ids.append(_json_int(path, node["id"], f"{w} id"))
        where.append(f"node {k}")
        loc = node.get("loc")
        if not isinstance(loc, dict) or "x" not in loc or "y" not in loc:
            raise MapError(path, f"{w} (id {ids[-1]}): missing 'loc' {{'x': .., 'y': ..}}")
        locs.append((_json_float(path, loc["x"], f"{w} loc.x"), _json_float(path, loc["y"], f"{w} loc.y")))
    if not ids:
        raise MapError(path, "navigation graph has no nodes")
    order = _check_ids(path, ids, where)
    nodes = np.asarray(locs, dtype=np.float64)[order]
    n = len(nodes)

    edges: list[tuple[int, int]] = []
    speed: list[float] = []
    clearance: list[float] = []
    stairs: list[bool] = []
    door: list[bool] = []
    seen: set[tuple[int, int]] = set()
    for j, edge in enumerate(data["edges"]):
        w = f"edge {j}"
        if not isinstance(edge, dict):
            raise MapError(path, f"{w}: expected an object, got {edge!r}")
        ends = []
        for key in ("s0_id", "s1_id"):
            if key not in edge:
                raise MapError(path, f"{w}: missing {key!r}")
            v = _json_int(path, edge[key], f"{w} {key}")
            if not 0 <= v < n:
                raise MapError(path, f"{w}: {key} {v} refers to no node (ids 0..{n - 1})")
            ends.append(v)
        ms = _json_float(path, edge.get("max_speed", DEFAULT_MAX_SPEED), f"{w} max_speed")
        if ms <= 0:
            raise MapError(path, f"{w}: max_speed must be > 0, got {ms}")
        mc = _json_float(path, edge.get("max_clearance", DEFAULT_MAX_CLEARANCE), f"{w} max_clearance")
        if mc < 0:
            raise MapError(path, f"{w}: max_clearance must be >= 0, got {mc}")
        hs = _json_bool(path, edge.get("has_stairs", False), f"{w} has_stairs")
        hd = _json_bool(path, edge.get("has_door", False), f"{w} has_door")
        key2 = (min(ends), max(ends))
        if ends[0] == ends[1] or key2 in seen:
            continue  # self-loop or repeat: ignored (documented in the module docstring)
        seen.add(key2)
        edges.append((ends[0], ends[1]))
        speed.append(ms)
        clearance.append(mc)
        stairs.append(hs)
        door.append(hd)
    return NavGraph(
        nodes=nodes,
        edges=np.asarray(edges, dtype=np.int64).reshape(-1, 2),
        edge_max_speed=np.asarray(speed, dtype=np.float64),
        edge_max_clearance=np.asarray(clearance, dtype=np.float64),
        edge_has_stairs=np.asarray(stairs, dtype=bool),
        edge_has_door=np.asarray(door, dtype=bool),
        source=str(path),
    )


def _load_v1(path: Path, text: str) -> NavGraph:
    ids: list[int] = []
    where: list[str] = []
    lines: list[int] = []
    locs: list[tuple[float, float]] = []
    nbrs: list[list[int]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = [f.strip() for f in line.split(",")]
        if len(fields) < 4:
            raise MapError(
                path,
                f"expected 'id, x, y, num_neighbors, n1, n2, ...', got {len(fields)} fields: {raw!r}",
                lineno,
            )
        try:
            nid = int(fields[0])
            count = int(fields[3])
            neigh = [int(f) for f in fields[4:]]
        except ValueError:
            raise MapError(path, f"node id and neighbour fields must be integers: {raw!r}", lineno) from None
        try:
            x, y = float(fields[1]), float(fields[2])
        except ValueError:
            raise MapError(path, f"x, y must be numbers: {raw!r}", lineno) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise MapError(path, f"non-finite node position: {raw!r}", lineno)
        if count < 0 or count != len(neigh):
            raise MapError(
                path, f"num_neighbors is {count} but {len(neigh)} neighbour ids follow: {raw!r}", lineno
            )
        ids.append(nid)
        where.append(f"line {lineno}")
        lines.append(lineno)
        locs.append((x, y))
        nbrs.append(neigh)
    if not ids:
        raise MapError(path, "navigation graph has no nodes")
    n = len(ids)
    for nid, lineno in zip(ids, lines, strict=True):
        if not 0 <= nid < n:
            raise MapError(path, f"node id {nid} outside 0..{n - 1} (ids must run 0..N-1)", lineno)
    first_line: dict[int, int] = {}
    for nid, lineno in zip(ids, lines, strict=True):
        if nid in first_line:
            raise MapError(path, f"duplicate node id {nid} (first on line {first_line[nid]})", lineno)
        first_line[nid] = lineno
    order = np.argsort(np.asarray(ids, dtype=np.int64), kind="stable")
    nodes = np.asarray(locs, dtype=np.float64)[order]
    edges: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    for nid, neigh, lineno in zip(ids, nbrs, lines, strict=True):
        for m in neigh:
            if not 0 <= m < n:
                raise MapError(path, f"node {nid}: neighbour {m} refers to no node (ids 0..{n - 1})", lineno)
            key = (min(nid, m), max(nid, m))
            if nid == m or key in seen:
                continue
            seen.add(key)
            edges.append((nid, m))
    return NavGraph.from_arrays(nodes, np.asarray(edges, dtype=np.int64).reshape(-1, 2), source=path)


def load_navgraph(path: str | Path) -> NavGraph:
    """Load a navigation graph: V2 JSON (``.json``) or legacy V1 text (any other suffix; a file whose
    content starts with ``{`` is read as V2 regardless).

    Raises:
        MapError: missing file, invalid JSON, bad or non-sequential ids (names the id), edges referring
            to unknown nodes, malformed fields; the message names the file and the node/edge index
            (V2) or the line (V1).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MapError(p, "no such file") from None
    except IsADirectoryError:
        raise MapError(p, "is a directory, expected a navigation-graph file") from None
    except UnicodeDecodeError as exc:
        raise MapError(p, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise MapError(p, f"cannot read: {exc.strerror or exc}") from None
    if p.suffix.lower() == ".json" or text.lstrip().startswith("{"):
        return _load_v2(p, text)
    return _load_v1(p, text)
