"""Navigation graphs: loading (V2 JSON, V1 text), projection and A* global planning."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agentd.world import (
    DEFAULT_MAX_CLEARANCE,
    DEFAULT_MAX_SPEED,
    MapError,
    NavGraph,
    NoPathError,
    load_navgraph,
)
from tests.shared_data import SHARED_MAPS

MAPS = SHARED_MAPS


def _write_v2(tmp_path: Path, nodes: list[Any], edges: list[Any], name: str = "g.navigation.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps({"nodes": nodes, "edges": edges}))
    return p


def _node(i: int, x: float, y: float) -> dict[str, Any]:
    return {"id": i, "loc": {"x": x, "y": y}}


def _edge(a: int, b: int, **kw: Any) -> dict[str, Any]:
    return {"s0_id": a, "s1_id": b, **kw}


def _polyline_length(path: np.ndarray) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


@pytest.fixture
def ell() -> NavGraph:
    """(0,0) — (4,0) — (4,3), plus a separate component (10,10) — (12,10)."""
    return NavGraph.from_arrays([[0, 0], [4, 0], [4, 3], [10, 10], [12, 10]], [[0, 1], [1, 2], [3, 4]])


# ---------------------------------------------------------------------- AHG2 route
def test_ahg2_route_between_far_nodes_follows_edges() -> None:
    g = load_navgraph(MAPS / "amrl/AHG2/AHG2.navigation.json")
    main = max(nx.connected_components(g.graph), key=len)
    ids = sorted(main)
    pts = g.nodes[ids]
    d = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
    i, j = np.unravel_index(np.argmax(d), d.shape)
    a, b = ids[i], ids[j]
    assert d[i, j] > 60.0  # really far apart (the building is ~80 m across)
    path = g.plan(g.nodes[a], g.nodes[b])
    np.testing.assert_allclose(path[0], g.nodes[a])
    np.testing.assert_allclose(path[-1], g.nodes[b])
    # every vertex is a graph node, and every step is a graph edge
    node_ids = []
    for p in path:
        k = int(np.argmin(np.hypot(*(g.nodes - p).T)))
        assert np.allclose(g.nodes[k], p)
        node_ids.append(k)
    for u, v in itertools.pairwise(node_ids):
        assert g.graph.has_edge(u, v), (u, v)
    length = _polyline_length(path)
    assert length >= float(np.hypot(*(g.nodes[a] - g.nodes[b]))) - 1e-9
    assert length == pytest.approx(nx.shortest_path_length(g.graph, a, b, weight="weight"))


def test_ahg2_route_from_off_graph_points() -> None:
    g = load_navgraph(MAPS / "amrl/AHG2/AHG2.navigation.json")
    start, goal = np.array([20.0, 64.0]), np.array([61.0, 40.0])
    path = g.plan(start, goal)
    np.testing.assert_array_equal(path[0], start)
    np.testing.assert_array_equal(path[-1], goal)
    _, ps, _ = g.project(start)
    _, pg, _ = g.project(goal)
    np.testing.assert_allclose(path[1], ps)
    np.testing.assert_allclose(path[-2], pg)
    assert _polyline_length(path) >= float(np.hypot(*(goal - start)))


def test_ahg2_isolated_nodes_kept() -> None:
    g = load_navgraph(MAPS / "amrl/AHG2/AHG2.navigation.json")
    assert sorted(nx.isolates(g.graph)) == [0, 5]
    assert sorted(len(c) for c in nx.connected_components(g.graph)) == [1, 1, 33]
    assert set(np.unique(g.edge_max_speed)) == {0.5, 2.0}


def test_door_graph_with_isolated_nodes() -> None:
    g = load_navgraph(MAPS / "socialgym/door/door.navigation.json")
    assert g.num_nodes == 44 and g.num_edges == 5
    assert nx.number_of_isolates(g.graph) == 38
    path = g.plan(g.nodes[0], g.nodes[22])
    np.testing.assert_allclose(path, g.nodes[[0, 20, 21, 22]])


# ---------------------------------------------------------------------- projection
def test_project_hand_checked(ell: NavGraph) -> None:
    e, p, t = ell.project([1.0, 2.0])
    assert e == 0
    np.testing.assert_allclose(p, [1.0, 0.0])
    assert t == pytest.approx(0.25)
    e, p, t = ell.project((5.0, 1.0))
    assert e == 1
    np.testing.assert_allclose(p, [4.0, 1.0])
    assert t == pytest.approx(1 / 3)
    e, p, t = ell.project(np.array([-1.0, -1.0]))  # beyond the end: clamped to the node
    assert e == 0 and t == 0.0
    np.testing.assert_allclose(p, [0.0, 0.0])
    e, p, t = ell.project([11.0, 9.0])
    assert e == 2
    np.testing.assert_allclose(p, [11.0, 10.0])
    assert t == pytest.approx(0.5)


def test_project_many_matches_project(ell: NavGraph) -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform(-2, 14, size=(50, 2))
    idx, proj, ts = ell.project_many(pts)
    for k, q in enumerate(pts):
        e, p, t = ell.project(q)
        assert idx[k] == e
        np.testing.assert_allclose(proj[k], p)
        assert ts[k] == pytest.approx(t)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=3, max_size=8),
    st.tuples(st.floats(-15, 15), st.floats(-15, 15)),
)
def test_project_is_nearest_point(coords: list[tuple[float, float]], q: tuple[float, float]) -> None:
    n = len(coords)
    g = NavGraph.from_arrays(coords, [[i, i + 1] for i in range(n - 1)])
    e, p, t = g.project(q)
    best = math.inf
    for a, b in g.edges:
        pa, pb = g.nodes[a], g.nodes[b]
        for s in np.linspace(0, 1, 201):
            best = min(best, float(np.hypot(*(pa + s * (pb - pa) - q))))
    dist = float(np.hypot(*(p - np.asarray(q))))
    assert dist <= best + 1e-9
    a, b = g.edges[e]
    np.testing.assert_allclose(p, g.nodes[a] + t * (g.nodes[b] - g.nodes[a]), atol=1e-9)
    assert 0.0 <= t <= 1.0


def test_project_without_edges_gives_nearest_node() -> None:
    g = NavGraph.from_arrays([[0, 0], [5, 5]], np.zeros((0, 2)))
    e, p, t = g.project([4, 4])
    assert e == -1 and t == 0.0
    np.testing.assert_array_equal(p, [5, 5])
    assert g.max_speed_near([0, 0]) == DEFAULT_MAX_SPEED
    np.testing.assert_array_equal(g.plan([4, 4], [6, 6]), [[4, 4], [5, 5], [6, 6]])
    with pytest.raises(NoPathError):
        g.plan([0, 1], [5, 4])


def test_max_speed_near() -> None:
    g = NavGraph.from_arrays([[0, 0], [4, 0], [4, 3]], [[0, 1], [1, 2]], max_speed=[2.0, 0.5])
    assert g.max_speed_near([1, 0.2]) == 2.0
    assert g.max_speed_near([4.3, 2]) == 0.5
    ahg2 = load_navgraph(MAPS / "amrl/AHG2/AHG2.navigation.json")
    assert ahg2.max_speed_near((ahg2.nodes[7] + ahg2.nodes[8]) / 2) == 0.5


# ---------------------------------------------------------------------- planning
def test_same_edge_goes_directly(ell: NavGraph) -> None:
    path = ell.plan([1.0, 1.0], [3.0, -1.0])
    np.testing.assert_allclose(path, [[1, 1], [1, 0], [3, 0], [3, -1]])
    # backwards along the same edge
    path = ell.plan([3.0, 0.5], [0.5, 0.5])
    np.testing.assert_allclose(path, [[3, 0.5], [3, 0], [0.5, 0], [0.5, 0.5]])


def test_plan_across_edges_through_node(ell: NavGraph) -> None:
    path = ell.plan([1.0, 0.5], [4.5, 2.0])
    np.testing.assert_allclose(path, [[1, 0.5], [1, 0], [4, 0], [4, 2], [4.5, 2]])


def test_plan_drops_duplicates_when_on_graph(ell: NavGraph) -> None:
    path = ell.plan([0.0, 0.0], [4.0, 3.0])
    np.testing.assert_allclose(path, [[0, 0], [4, 0], [4, 3]])
    assert np.all(np.hypot(*np.diff(path, axis=0).T) > 0)


def test_no_path_between_components_raises(ell: NavGraph) -> None:
    with pytest.raises(NoPathError) as exc:
        ell.plan([1.0, 0.5], [11.0, 10.5])
    assert isinstance(exc.value, MapError)
    assert "disconnected" in str(exc.value)


def test_no_path_on_real_disconnected_graph() -> None:
    g = load_navgraph(MAPS / "socialgym/hallway/hallway.navigation.json")
    # the hallway graph has 3 edges (7-21-22-33); points near isolated start nodes project onto them
    path = g.plan(g.nodes[7], g.nodes[33])
    np.testing.assert_allclose(path, g.nodes[[7, 21, 22, 33]])
    two = NavGraph.from_arrays(np.vstack([g.nodes, [[50, 50], [60, 50]]]), np.vstack([g.edges, [[44, 45]]]))
    with pytest.raises(NoPathError, match=r"disconnected"):
        two.plan(g.nodes[7], [55, 51])


def test_plan_is_pure(ell: NavGraph) -> None:
    before_nodes = sorted(ell.graph.nodes)
    before_edges = sorted(ell.graph.edges)
    ell.plan([1.0, 0.5], [4.5, 2.0])
    with pytest.raises(NoPathError):
        ell.plan([1.0, 0.5], [11.0, 10.5])
    assert sorted(ell.graph.nodes) == before_nodes
    assert sorted(ell.graph.edges) == before_edges
    with pytest.raises(nx.NetworkXError):
        ell.graph.add_edge(0, 3)
    with pytest.raises(ValueError):
        ell.nodes[0, 0] = 9.0
    with pytest.raises(AttributeError):
        ell.nodes = np.zeros((1, 2))  # type: ignore[misc]


def test_stairs_avoided_unless_allowed() -> None:
    # square 0-1-2-3 with a stairs shortcut 0-2
    nodes = [[0, 0], [5, 0], [5, 5], [0, 5]]
    edges = [[0, 1], [1, 2], [2, 3], [3, 0], [0, 2]]
    g = NavGraph.from_arrays(nodes, edges, has_stairs=[False, False, False, False, True])
    direct = g.plan([0, 0], [5, 5], avoid_stairs=False)
    np.testing.assert_allclose(direct, [[0, 0], [5, 5]])
    around = g.plan([0, 0], [5, 5])
    assert len(around) == 3
    assert _polyline_length(around) == pytest.approx(10.0)
    only_stairs = NavGraph.from_arrays([[0, 0], [5, 0]], [[0, 1]], has_stairs=[True])
    with pytest.raises(NoPathError, match=r"stairs"):
        only_stairs.plan([0, 1], [5, 1])
    np.testing.assert_allclose(
        only_stairs.plan([0, 1], [5, 1], avoid_stairs=False), [[0, 1], [0, 0], [5, 0], [5, 1]]
    )


def test_plan_rejects_non_finite(ell: NavGraph) -> None:
    with pytest.raises(ValueError):
        ell.plan([math.nan, 0], [1, 1])


@settings(max_examples=40, deadline=None)
@given(
    st.tuples(st.floats(-1, 9), st.floats(-1, 9)),
    st.tuples(st.floats(-1, 9), st.floats(-1, 9)),
)
def test_grid_plan_properties(start: tuple[float, float], goal: tuple[float, float]) -> None:
    n = 5
    nodes = [[2.0 * (k % n), 2.0 * (k // n)] for k in range(n * n)]
    edges = [[k, k + 1] for k in range(n * n) if k % n < n - 1] + [[k, k + n] for k in range(n * (n - 1))]
    g = NavGraph.from_arrays(nodes, edges)
    path = g.plan(start, goal)
    np.testing.assert_array_equal(path[0], start)
    np.testing.assert_array_equal(path[-1], goal)
    assert _polyline_length(path) >= math.dist(start, goal) - 1e-9
    # along the grid the route between the projections is a Manhattan path
    _, ps, _ = g.project(start)
    _, pg, _ = g.project(goal)
    inner = _polyline_length(path) - math.dist(start, ps) - math.dist(pg, goal)
    manhattan = abs(ps[0] - pg[0]) + abs(ps[1] - pg[1])
    assert inner >= manhattan - 1e-6  # plan merges points closer than 1e-9 m
    assert g.graph.number_of_nodes() == n * n


def test_plan_keeps_exact_endpoints_when_nearly_equal(ell: NavGraph) -> None:
    path = ell.plan([0.0, 0.0], [0.0, 1e-10])
    np.testing.assert_array_equal(path, [[0.0, 0.0], [0.0, 1e-10]])
    np.testing.assert_array_equal(ell.plan([1.0, 0.0], [1.0, 0.0]), [[1.0, 0.0]])
    path = ell.plan([1.0, 1.0], [4.0, 1e-12])  # goal a hair off node 1
    np.testing.assert_array_equal(path[-1], [4.0, 1e-12])


# ---------------------------------------------------------------------- loading: V2 JSON
def test_v2_defaults_for_missing_fields(tmp_path: Path) -> None:
    p = _write_v2(
        tmp_path,
        [_node(0, 0, 0), _node(1, 3, 4), _node(2, 3, 0)],
        [_edge(0, 1), _edge(1, 2, max_speed=1.5, has_door=True, has_stairs=True, max_clearance=0.4)],
    )
    g = load_navgraph(p)
    np.testing.assert_array_equal(g.edge_max_speed, [DEFAULT_MAX_SPEED, 1.5])
    np.testing.assert_array_equal(g.edge_max_clearance, [DEFAULT_MAX_CLEARANCE, 0.4])
    np.testing.assert_array_equal(g.edge_has_door, [False, True])
    np.testing.assert_array_equal(g.edge_has_stairs, [False, True])
    assert g.graph.edges[0, 1]["weight"] == pytest.approx(5.0)
    assert g.source == str(p)


def test_v2_ids_out_of_order_are_sorted(tmp_path: Path) -> None:
    p = _write_v2(tmp_path, [_node(1, 1, 1), _node(0, 0, 0)], [_edge(0, 1)])
    g = load_navgraph(p)
    np.testing.assert_array_equal(g.nodes, [[0, 0], [1, 1]])


@pytest.mark.parametrize(
    ("ids", "fragment"),
    [
        ([0, 1, 3], "node id 3"),
        ([0, 1, 1], "duplicate node id 1"),
        ([1, 2, 3], "node id 3"),
        ([0, -1, 2], "node id -1"),
    ],
)
def test_v2_wrong_id_sequence(tmp_path: Path, ids: list[int], fragment: str) -> None:
    p = _write_v2(tmp_path, [_node(i, float(k), 0.0) for k, i in enumerate(ids)], [])
    with pytest.raises(MapError) as exc:
        load_navgraph(p)
    assert "g.navigation.json" in str(exc.value)
    assert fragment in str(exc.value)
    assert "0..N-1" in str(exc.value)


def test_v2_dangling_edge(tmp_path: Path) -> None:
    p = _write_v2(tmp_path, [_node(0, 0, 0), _node(1, 1, 0)], [_edge(0, 1), _edge(1, 7)])
    with pytest.raises(MapError) as exc:
        load_navgraph(p)
    msg = str(exc.value)
    assert "g.navigation.json" in msg and "edge 1" in msg and "s1_id 7" in msg


@pytest.mark.parametrize(
    ("edge", "fragment"),
    [
        ({"s0_id": 0}, "edge 0: missing 's1_id'"),
        (_edge(0, 1, max_speed="fast"), "edge 0 max_speed"),
        (_edge(0, 1, max_speed=0), "max_speed must be > 0"),
        (_edge(0, 1, has_door="yes"), "edge 0 has_door"),
        (_edge(0, 1.5), "edge 0 s1_id"),
    ],
)
def test_v2_bad_edge_fields(tmp_path: Path, edge: dict[str, Any], fragment: str) -> None:
    p = _write_v2(tmp_path, [_node(0, 0, 0), _node(1, 1, 0)], [edge])
    with pytest.raises(MapError, match=r"g\.navigation\.json") as exc:
        load_navgraph(p)
    assert fragment in str(exc.value)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ('{"nodes": []', "invalid JSON"),
        ("[]", "expected a JSON object"),
        ('{"nodes": [], "edges": []}', "no nodes"),
        ('{"nodes": [{"id": 0, "loc": {"x": 0}}], "edges": []}', "node 0 (id 0): missing 'loc'"),
        ('{"nodes": [{"id": 0, "loc": {"x": 0, "y": 0}}]}', "missing or non-list 'edges'"),
        ('{"nodes": [{"id": 0, "loc": {"x": NaN, "y": 0}}], "edges": []}', "non-finite"),
    ],
)
def test_v2_malformed(tmp_path: Path, text: str, fragment: str) -> None:
    p = tmp_path / "m.navigation.json"
    p.write_text(text)
    with pytest.raises(MapError, match=r"m\.navigation\.json") as exc:
        load_navgraph(p)
    assert fragment in str(exc.value)


def test_v2_self_loops_and_repeats_dropped(tmp_path: Path) -> None:
    p = _write_v2(
        tmp_path,
        [_node(0, 0, 0), _node(1, 1, 0), _node(2, 2, 0)],
        [_edge(0, 1, max_speed=1.0), _edge(1, 0, max_speed=9.0), _edge(2, 2), _edge(1, 2)],
    )
    g = load_navgraph(p)
    np.testing.assert_array_equal(g.edges, [[0, 1], [1, 2]])
    np.testing.assert_array_equal(g.edge_max_speed, [1.0, DEFAULT_MAX_SPEED])


def test_missing_graph_file(tmp_path: Path) -> None:
    with pytest.raises(MapError, match=r"x\.navigation\.json: no such file"):
        load_navgraph(tmp_path / "x.navigation.json")


def test_constructor_validates() -> None:
    with pytest.raises(MapError, match=r"outside"):
        NavGraph.from_arrays([[0, 0], [1, 1]], [[0, 2]])
    with pytest.raises(MapError, match=r"listed twice"):
        NavGraph.from_arrays([[0, 0], [1, 1]], [[0, 1], [1, 0]])
    with pytest.raises(MapError, match=r"no nodes"):
        NavGraph.from_arrays(np.zeros((0, 2)), np.zeros((0, 2)))


# ---------------------------------------------------------------------- loading: V1 text
def test_v1_text_parsed(tmp_path: Path) -> None:
    p = tmp_path / "old.navigation.txt"
    p.write_text(
        "# legacy graph\n0, 1.7, 74.3, 1, 1\n1, 1.7, 30.0, 2, 0, 2\n\n2, 10.0, 30.0, 1, 1\n3, 50.0, 50.0, 0\n"
    )
    g = load_navgraph(p)
    np.testing.assert_allclose(g.nodes, [[1.7, 74.3], [1.7, 30.0], [10.0, 30.0], [50.0, 50.0]])
    np.testing.assert_array_equal(g.edges, [[0, 1], [1, 2]])
    np.testing.assert_array_equal(g.edge_max_speed, [DEFAULT_MAX_SPEED] * 2)
    assert g.graph.degree[3] == 0
    path = g.plan([1.7, 74.3], [10.0, 30.0])
    np.testing.assert_allclose(path, [[1.7, 74.3], [1.7, 30.0], [10.0, 30.0]])


@pytest.mark.parametrize(
    ("text", "line", "fragment"),
    [
        ("0, 0, 0, 1, 1\n1, 1, 0, 2, 0\n", 2, "num_neighbors is 2"),
        ("0, 0, 0, 1, 1\n1, x, 0, 1, 0\n", 2, "x, y must be numbers"),
        ("0, 0, 0, 1, 1\n1, 1, 0, 1, 5\n", 2, "neighbour 5"),
        ("0, 0, 0, 1, 1\n2, 1, 0, 1, 0\n", 2, "node id 2"),
        ("0, 0, 0\n", 1, "got 3 fields"),
        ("0, 0, 0, 0\n0, 1, 1, 0\n", 2, "duplicate node id 0"),
        ("0, 0, 0, 0\n1, 1, inf, 0\n", 2, "non-finite"),
    ],
)
def test_v1_errors_name_line(tmp_path: Path, text: str, line: int, fragment: str) -> None:
    p = tmp_path / "bad.navigation.txt"
    p.write_text(text)
    with pytest.raises(MapError) as exc:
        load_navgraph(p)
    assert f"bad.navigation.txt: line {line}" in str(exc.value)
    assert fragment in str(exc.value)
