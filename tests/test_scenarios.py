"""Bundled scenarios and the scenario loader / trial sampler (agentd.sim.scenario).

Geometry checks here are computed independently of the code under test (own point-in-polygon, own
segment intersection), so a bug in the sampler's free-space test cannot hide itself.
"""

from __future__ import annotations

import importlib.util
import itertools
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from agentd.core.config import load_robot_config
from agentd.resources import bundled_map_dir
from agentd.sim.scenario import (
    SEPARATION_SLACK,
    Scenario,
    ScenarioError,
    TrialRobot,
    check_fit,
    list_bundled_scenarios,
    load_scenario,
    max_robots,
    sample_trial,
)
from agentd.world import load_map
from tests.shared_data import SHARED_MAPS

BUNDLED = [
    "doorway",
    "doorway-swap",
    "intersection",
    "intersection-4way",
    "doorway-lab",
    "intersection-lab",
    "hallway",
]
#: Scenarios that cannot hold 10 robots of their default kind (small lab spaces, 3 × 3 m rooms).
TEN_DO_NOT_FIT = {"doorway-lab", "intersection-lab", "hallway"}
SOCIALGYM_DOOR = SHARED_MAPS / "socialgym" / "door"
REPO = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------------------ independent geometry
def _inside(poly: np.ndarray, p: np.ndarray) -> bool:
    """Even-odd point-in-polygon (p strictly inside assumed, never on the boundary)."""
    x, y = p
    inside = False
    for (x1, y1), (x2, y2) in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def _outline(walls: np.ndarray) -> np.ndarray:
    """The bundled maps' walls are one closed polygon, written edge after edge."""
    assert np.allclose(walls[1:, :2], walls[:-1, 2:]), "wall segments do not chain"
    assert np.allclose(walls[0, :2], walls[-1, 2:]), "wall outline is not closed"
    return walls[:, :2]


def _dist_to_walls(p: np.ndarray, walls: np.ndarray) -> float:
    a, b = walls[:, :2], walls[:, 2:]
    d = b - a
    t = np.clip(np.sum((p - a) * d, axis=1) / np.sum(d * d, axis=1), 0, 1)
    return float(np.min(np.hypot(*(a + t[:, None] * d - p).T)))


def _segments_intersect(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    def on_seg(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> bool:
        return (
            min(a[0], b[0]) - 1e-12 <= c[0] <= max(a[0], b[0]) + 1e-12
            and min(a[1], b[1]) - 1e-12 <= c[1] <= max(a[1], b[1]) + 1e-12
        )

    if np.allclose(p1, p2):
        return False
    o1, o2, o3, o4 = orient(p1, p2, q1), orient(p1, p2, q2), orient(q1, q2, p1), orient(q1, q2, p2)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return True
    return any(
        abs(o) < 1e-12 and on_seg(a, b, c)
        for o, a, b, c in ((o1, p1, p2, q1), (o2, p1, p2, q2), (o3, q1, q2, p1), (o4, q1, q2, p2))
    )


def _polyline_crosses(path: np.ndarray, walls: np.ndarray) -> bool:
    return any(
        _segments_intersect(path[k], path[k + 1], w[:2], w[2:]) for k in range(len(path) - 1) for w in walls
    )


def _body(kind: str) -> tuple[float, float]:
    """(circumscribed radius, margin) in m, from the robot config (zero base-link offset)."""
    cfg = load_robot_config(kind)
    return math.hypot(cfg.footprint.length / 2, cfg.footprint.width / 2), cfg.planner.obstacle_margin


def _cut_tail(path: np.ndarray, cut: float) -> list[tuple[float, float]]:
    """The polyline without its final ``cut`` metres, walking back from its end (empty if none is left)."""
    pts = [(float(x), float(y)) for x, y in path]
    left = cut
    while len(pts) >= 2:
        (x0, y0), (x1, y1) = pts[-2], pts[-1]
        seg = math.hypot(x1 - x0, y1 - y0)
        if seg > left:
            f = (seg - left) / seg
            pts[-1] = (x0 + f * (x1 - x0), y0 + f * (y1 - y0))
            return pts
        left -= seg
        pts.pop()
    return pts if left <= 1e-12 else []


def _dist_to_polyline(p: tuple[float, float], pts: list[tuple[float, float]]) -> float:
    if not pts:
        return math.inf
    best = math.dist(p, pts[0])
    for (x0, y0), (x1, y1) in itertools.pairwise(pts):
        dx, dy = x1 - x0, y1 - y0
        l2 = dx * dx + dy * dy
        t = 0.0 if l2 == 0 else min(1.0, max(0.0, ((p[0] - x0) * dx + (p[1] - y0) * dy) / l2))
        best = min(best, math.hypot(p[0] - x0 - t * dx, p[1] - y0 - t * dy))
    return best


def _route_blockers(sc: Scenario, robots: list[TrialRobot]) -> list[str]:
    """Pairs where robot j, parked at its goal (a disc: half footprint diagonal + margin), comes closer
    to robot i's global route (start to goal, without its final disc + half-envelope metres) than half
    robot i's envelope (width / 2 + margin) + that disc."""
    graph = sc.map_data().graph
    routes = [graph.plan(r.start[:2], r.goal) for r in robots]
    out = []
    for i, ri in enumerate(robots):
        cfg_i = load_robot_config(ri.kind)
        half_env = cfg_i.footprint.width / 2 + cfg_i.planner.obstacle_margin
        for j, rj in enumerate(robots):
            if i == j:
                continue
            disc = sum(_body(rj.kind))
            need = half_env + disc
            d = _dist_to_polyline(rj.goal, _cut_tail(routes[i], need))
            if d < need - 1e-9:
                out.append(f"{rj.robot_id} parked at {rj.goal} is {d:.3f} m from the route of {ri.robot_id}")
    return out


def _assert_valid_trial(sc: Scenario, robots: list[TrialRobot]) -> None:
    walls = sc.walls
    poly = _outline(walls)
    assert [r.robot_id for r in robots] == [f"r{i}" for i in range(len(robots))]
    bodies = [_body(r.kind) for r in robots]
    for r, (rad, m) in zip(robots, bodies, strict=True):
        for p in (np.array(r.start[:2]), np.array(r.goal)):
            assert _inside(poly, p), f"{sc.name}: {r.robot_id} at {p} is outside the free space"
            assert _dist_to_walls(p, walls) >= rad + m - 1e-9, (
                f"{sc.name}: {r.robot_id} at {p} too near a wall"
            )
        assert -math.pi - 1e-6 <= r.start[2] <= math.pi + 1e-6
    for (i, a), (j, b) in itertools.combinations(enumerate(robots), 2):
        need = sum(bodies[i]) + sum(bodies[j]) + SEPARATION_SLACK
        assert math.dist(a.start[:2], b.start[:2]) >= need - 1e-9, f"{sc.name}: starts of {i}, {j} overlap"
        assert math.dist(a.goal, b.goal) >= need - 1e-9, f"{sc.name}: goals of {i}, {j} too close"
        if sc.spec.goals_clear_of_starts:
            assert math.dist(a.goal, b.start[:2]) >= need - 1e-9
            assert math.dist(b.goal, a.start[:2]) >= need - 1e-9
    if sc.spec.groups is not None:
        assert not _route_blockers(sc, robots), f"{sc.name}: {_route_blockers(sc, robots)}"


# ------------------------------------------------------------------------------------------ bundled
def test_bundled_scenarios_are_listed() -> None:
    assert sorted(BUNDLED) == list_bundled_scenarios()


def test_generated_files_are_up_to_date(monkeypatch: pytest.MonkeyPatch) -> None:
    """The committed map files are exactly what tools/make_maps.py writes."""
    spec = importlib.util.spec_from_file_location("make_maps", REPO / "tools" / "make_maps.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "make_maps", mod)
    spec.loader.exec_module(mod)
    assert mod.main(["--check", "--out", str(bundled_map_dir())]) == 0


@pytest.mark.parametrize("name", BUNDLED)
def test_map_is_closed_and_graph_well_formed(name: str) -> None:
    sc = load_scenario(name)
    md = load_map(name)
    assert np.array_equal(md.walls, sc.walls)
    _outline(md.walls)  # closed outline
    assert np.all(md.graph.edge_max_speed == 2.0)
    assert np.all(md.graph.edge_max_clearance == 1.0)
    assert md.graph.degrees.min() >= 1  # no isolated nodes
    poly = _outline(md.walls)
    for node in md.graph.nodes:
        assert _inside(poly, node), f"{name}: nav node {node} outside the free space"
    for e in md.graph.edge_segments():
        assert not _polyline_crosses(e.reshape(2, 2), md.walls), f"{name}: nav edge {e} crosses a wall"


@pytest.mark.parametrize("name", BUNDLED)
def test_every_free_point_projects_within_its_room(name: str) -> None:
    """The planner projects start and goal onto the nearest edge: from anywhere in the free space that
    first leg must not pass through a wall."""
    md = load_map(name)
    poly = _outline(md.walls)
    x0, y0, x1, y1 = md.bounds()
    step = 0.25 if (x1 - x0) * (y1 - y0) > 50 else 0.1
    pts = [
        np.array([x, y])
        for x in np.arange(x0 + step / 2, x1, step)
        for y in np.arange(y0 + step / 3, y1, step)
        if _inside(poly, np.array([x, y]))
    ]
    assert len(pts) > 100
    _, proj, _ = md.graph.project_many(np.array(pts))
    bad = [p for p, q in zip(pts, proj, strict=True) if _polyline_crosses(np.array([p, q]), md.walls)]
    assert not bad, f"{name}: {len(bad)} free points project through a wall, e.g. {bad[:3]}"


@pytest.mark.parametrize("name", BUNDLED)
@pytest.mark.parametrize("n", [3, 10])
def test_sample_bundled(name: str, n: int) -> None:
    sc = load_scenario(name)
    if n == 10 and name in TEN_DO_NOT_FIT:
        with pytest.raises(ScenarioError, match=r"at most (\d+) fit") as info:
            sample_trial(sc, n, None, 0)
        assert f"at most {max_robots(sc)} fit" in str(info.value)
        assert max_robots(sc) < 10
        return
    robots = sample_trial(sc, n, None, 0)
    assert len(robots) == n
    assert all(r.kind == sc.default_kind for r in robots)
    _assert_valid_trial(sc, robots)
    assert sample_trial(sc, n, None, 0) == robots  # deterministic
    others = [sample_trial(sc, n, None, s) for s in range(1, 6)]
    assert any(o != robots for o in others), "another seed should give another trial"
    for o in others:
        _assert_valid_trial(sc, o)


@pytest.mark.parametrize("name", BUNDLED)
def test_sampled_paths_stay_in_free_space(name: str) -> None:
    sc = load_scenario(name)
    md = load_map(name)
    n = min(10, max_robots(sc))
    for seed in range(4):
        for r in sample_trial(sc, n, None, seed):
            path = md.graph.plan(r.start[:2], r.goal)
            assert path.shape[1] == 2 and len(path) >= 2
            assert np.allclose(path[0], r.start[:2]) and np.allclose(path[-1], r.goal)
            assert not _polyline_crosses(path, md.walls), f"{name}: path of {r} crosses a wall"


@pytest.mark.parametrize("name", BUNDLED)
def test_max_robots_is_exact(name: str) -> None:
    sc = load_scenario(name)
    m = max_robots(sc)
    assert m >= sc.default_robots
    _assert_valid_trial(sc, sample_trial(sc, m, None, 7))
    with pytest.raises(ScenarioError, match=f"at most {m} fit"):
        sample_trial(sc, m + 1, None, 7)


@pytest.mark.parametrize("name", BUNDLED)
def test_every_listed_kind_fits_and_samples(name: str) -> None:
    sc = load_scenario(name)
    assert sc.kinds is not None
    for kind in sc.kinds:
        check_fit(sc, load_robot_config(kind))
        n = min(3, max_robots(sc, kind))
        assert n >= 2, f"{name}: {kind} can barely be placed"
        robots = sample_trial(sc, n, kind, 3)
        assert {r.kind for r in robots} == {kind}
        _assert_valid_trial(sc, robots)


def test_expected_capacities() -> None:
    assert max_robots(load_scenario("doorway-lab"), "f110") == 3
    assert max_robots(load_scenario("intersection-lab"), "f110") == 4
    assert max_robots(load_scenario("intersection-lab"), "jackal") == 4
    assert 7 <= max_robots(load_scenario("hallway"), "jackal") < 10
    for name in ("doorway", "doorway-swap", "intersection", "intersection-4way"):
        assert max_robots(load_scenario(name), "jackal") >= 15, name  # 10 fit with room to spare


# ------------------------------------------------------------------------------- parked robots' way
@pytest.mark.parametrize("name", BUNDLED)
def test_parked_robots_do_not_block_routes(name: str) -> None:
    """No robot parked at its goal sits on another robot's way (DESIGN.md §4), for many trials."""
    sc = load_scenario(name)
    m = max_robots(sc)
    for n in (3, 5, 10):
        if n > m:
            continue
        for seed in range(10):
            robots = sample_trial(sc, n, None, seed)
            assert len(robots) == n
            assert not _route_blockers(sc, robots), f"{name}, n={n}, seed={seed}"


def test_doorway_trial_2_regression() -> None:
    """Trial 2 of a 5-robot doorway run with seed 0 put r2's goal at (2.6, −1.8), on r1's way to
    (3.1, −4.45) through the fan of rays from the hub (2, 0): r1 could never arrive."""
    sc = load_scenario("doorway")
    sample_seed = int(np.random.SeedSequence([0, 2]).generate_state(1)[0])  # as the runner seeds trial 2
    robots = sample_trial(sc, 5, None, sample_seed)
    assert (2.6, -1.8) not in [r.goal for r in robots]
    assert not _route_blockers(sc, robots)
    _assert_valid_trial(sc, robots)
    assert sample_trial(sc, 5, None, sample_seed) == robots


def test_goals_in_a_row_on_one_route_fit_one_at_a_time(tmp_path: Path) -> None:
    """Goals along the ray y = 0 of the doorway's right room: any robot parked there blocks the way to
    the others, so only one fits, and asking for two is a clear error, not a bad layout."""
    path = _copy_scenario(tmp_path, "doorway")
    data = yaml.safe_load(path.read_text())
    data["groups"][0]["goal"] = {"points": [[4.0, 0.0], [5.5, 0.0], [7.0, 0.0]]}
    path.write_text(yaml.safe_dump(data))
    sc = load_scenario(path)
    assert max_robots(sc) == 1
    assert len(sample_trial(sc, 1, None, 0)) == 1
    with pytest.raises(ScenarioError, match=r"at most 1 fit.*another robot's route"):
        sample_trial(sc, 2, None, 0)
    # goals side by side across the way in (perpendicular to the approach) are fine
    data["groups"][0]["goal"] = {"points": [[7.0, -2.7], [7.0, 2.7], [5.0, 0.0]]}
    path.write_text(yaml.safe_dump(data))
    sc = load_scenario(path)
    assert max_robots(sc) == 3
    _assert_valid_trial(sc, sample_trial(sc, 3, None, 0))


def test_explicit_robots_are_not_route_checked(tmp_path: Path) -> None:
    """An explicit list is the user's choice: goals on each other's way are kept as given."""
    robots = [
        {"start": [-5.0, 2.0, 0.0], "goal": [7.0, 0.0]},
        {"start": [-5.0, -2.0, 0.0], "goal": [4.0, 0.0]},
    ]
    sc = load_scenario(_copy_scenario(tmp_path, "doorway", groups=None, robots=robots))
    trial = sample_trial(sc, 2, None, 0)
    assert [r.goal for r in trial] == [(7.0, 0.0), (4.0, 0.0)]
    assert _route_blockers(sc, trial)  # r1 parked at (4, 0) sits on r0's way: allowed here


def test_scenario_exposes_zones_and_gap() -> None:
    sc = load_scenario("doorway")
    assert sc.gap_width == 1.0
    assert sc.gap_line is not None and np.allclose(sc.gap_line, [[0, -0.5], [0, 0.5]])
    assert sc.gap_line_tuple == ((0.0, -0.5), (0.0, 0.5))
    assert [z.name for z in sc.zones] == ["door"]
    assert sc.zones[0].polygon.shape == (4, 2)
    assert np.allclose(sc.zones[0].bbox(), (-2, -1, 2, 1))
    assert sc.time_limit == 75.0 and sc.success_radius == 0.5
    assert sc.default_kind == "jackal" and sc.default_robots == 4
    inter = load_scenario("intersection")
    assert inter.gap_line is None and inter.gap_width is None and inter.narrowest_passage == 4.0
    assert np.isclose(inter.zones[0].area, 16.0)
    hall = load_scenario("hallway")
    assert hall.narrowest_passage == 1.0 and hall.gap_width == 1.0
    lab = load_scenario("intersection-lab")
    assert 2.5 <= lab.zones[0].area <= 4.0


# ------------------------------------------------------------------------------------ flows/headings
def test_doorway_flows_and_headings() -> None:
    sc = load_scenario("doorway")
    for r in sample_trial(sc, 10, None, 1):
        assert -7.5 <= r.start[0] <= -2.5 and 2.5 <= r.goal[0] <= 7.5
        to_zone = math.atan2(-r.start[1], -r.start[0])  # the zone's centroid is the origin
        assert math.cos(r.start[2] - to_zone) > 0.999
    swap = load_scenario("doorway-swap")
    for i, r in enumerate(sample_trial(swap, 6, None, 1)):
        side = -1 if i % 2 == 0 else 1
        assert side * r.start[0] > 2 and side * r.goal[0] < -2


def test_intersection_4way_goes_to_another_arm() -> None:
    sc = load_scenario("intersection-4way")

    def arm(p: tuple[float, ...]) -> str:
        x, y = p[0], p[1]
        return ("right" if x > 0 else "left") if abs(x) > abs(y) else ("top" if y > 0 else "bottom")

    seen = set()
    for seed in range(5):
        robots = sample_trial(sc, 8, None, seed)
        assert [arm(r.start) for r in robots[:4]] == ["bottom", "left", "top", "right"]
        for r in robots:
            assert arm(r.goal) != arm(r.start)
            seen.add((arm(r.start), arm(r.goal)))
    assert len(seen) >= 8  # goals really are random among the other arms


def test_intersection_lab_one_robot_per_arm() -> None:
    sc = load_scenario("intersection-lab")
    robots = sample_trial(sc, 4, None, 0)
    starts = np.array([r.start[:2] for r in robots])
    assert np.allclose(np.hypot(*starts.T), math.hypot(2.5, 0.35))
    for r in robots:
        to_centre = math.atan2(-r.start[1], -r.start[0])
        assert math.cos(r.start[2] - to_centre) > 0.98  # facing the centre (from the right-hand lane)
        assert math.hypot(*r.goal) > 3.3  # at an arm's end
        assert math.dist(r.goal, r.start[:2]) > 3.0  # on another arm
    assert len({r.goal for r in robots}) == 4


def test_doorway_lab_arc_and_goals() -> None:
    sc = load_scenario("doorway-lab")
    for seed in range(5):
        for r in sample_trial(sc, 3, None, seed):
            assert math.isclose(math.hypot(r.start[0], r.start[1]), 1.8, abs_tol=1e-6)
            assert r.start[0] < 0
            assert math.cos(r.start[2] - math.atan2(-r.start[1], -r.start[0])) > 0.9999  # facing the gap
            assert math.isclose(r.goal[0], 1.2)


# ---------------------------------------------------------------------------------------- fit checks
def test_check_fit_refuses_jackal_in_doorway_lab() -> None:
    sc = load_scenario("doorway-lab")
    with pytest.raises(ScenarioError) as info:
        check_fit(sc, load_robot_config("jackal"))
    msg = str(info.value)
    assert "0.5" in msg and "0.43" in msg and "gap" in msg and "margin" in msg
    with pytest.raises(ScenarioError, match="does not fit"):
        check_fit(sc, load_robot_config("spot"))
    with pytest.raises(ScenarioError, match="does not fit"):
        sample_trial(sc, 3, "jackal", 0)
    check_fit(sc, load_robot_config("f110"))


def test_check_fit_refuses_unlisted_kind() -> None:
    sc = load_scenario("intersection-lab")
    with pytest.raises(ScenarioError, match=r"not one of the kinds.*f110, jackal"):
        check_fit(sc, load_robot_config("spot"))


def test_check_fit_uses_narrowest_passage(tmp_path: Path) -> None:
    path = _copy_scenario(tmp_path, "hallway", narrowest_passage=0.6, kinds=None)
    sc = load_scenario(path)
    assert sc.narrowest_passage == 0.6
    with pytest.raises(ScenarioError, match=r"narrowest passage is 0\.6 m"):
        check_fit(sc, load_robot_config("jackal"))  # 0.63 ≥ 0.6
    check_fit(sc, load_robot_config("f110"))  # 0.40 < 0.6, and no kinds list: any kind


# ------------------------------------------------------------------------------------------- errors
def _copy_scenario(tmp_path: Path, name: str, **changes: object) -> Path:
    """A copy of a bundled scenario in tmp_path pointing at the bundled map, with top-level changes."""
    data = yaml.safe_load((bundled_map_dir() / name / f"{name}.scenario.yaml").read_text())
    data["map"] = name
    for k, v in changes.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = v
    out = tmp_path / f"my-{name}.scenario.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def test_unknown_key_names_the_key_path(tmp_path: Path) -> None:
    path = _copy_scenario(tmp_path, "doorway")
    data = yaml.safe_load(path.read_text())
    data["groups"][0]["heding"] = "zone"
    data["defaults"]["robotz"] = 3
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert f"{path}: groups.0.heding: unknown key" in msg
    assert f"{path}: defaults.robotz: unknown key" in msg


def _two_region_keys(d: dict) -> None:
    d["groups"][0]["start"]["arc"] = {"center": [0, 0], "radius": 1, "from_deg": 0, "to_deg": 9}


def _kind_not_in_kinds(d: dict) -> None:
    d["defaults"]["kind"] = "spot"
    d["kinds"] = ["jackal"]


@pytest.mark.parametrize(
    ("mutate", "key", "text"),
    [
        (_two_region_keys, "groups.0.start", "exactly one of"),
        (lambda d: d["groups"][0].update(heading="north"), "groups.0.heading", "expected one of"),
        (lambda d: d["groups"][0]["goal"].update(rect=[3, 0, 1, 2]), "groups.0.goal.0", "xmin ≤ xmax"),
        (lambda d: d.update(robots=[{"start": [0, 0, 0], "goal": [1, 1]}]), "(top level)", "either 'groups'"),
        (lambda d: d["defaults"].update(time_limit=-1), "defaults.time_limit", "greater than 0"),
        (_kind_not_in_kinds, "defaults.kind", "'spot' is not one of kinds"),
        (lambda d: d["zones"][0].update(polygon=[[0, 0], [1, 1]]), "zones.0.polygon", "at least 3"),
        (lambda d: d["zones"][0].update(kind="roundabout"), "zones.0.kind", "'passage' or 'junction'"),
        (lambda d: d.update(map="no-such-map"), "map", "neither a bundled map"),
        (lambda d: d["gap"].update(width=".5m"), "gap.width", "valid number"),
        (lambda d: d["groups"][0].update(goal_choice="other-group"), "groups.0.goal_choice", "two groups"),
        (lambda d: d.update(zones=[]), "groups.0.heading", "'zone' needs at least one entry in 'zones'"),
        (
            lambda d: d.pop("gap") and d["groups"][0].update(heading="gap"),
            "groups.0.heading",
            "needs a 'gap'",
        ),
        (lambda d: d["groups"][0].update(heading=True), "groups.0.heading", "expected one of"),
        (lambda d: d["groups"][0]["start"].update(rect=[0, 0, 1]), "groups.0.start.rect", "got 3 numbers"),
    ],
)
def test_invalid_values_name_the_key(tmp_path: Path, mutate: object, key: str, text: str) -> None:
    path = _copy_scenario(tmp_path, "doorway")
    data = yaml.safe_load(path.read_text())
    mutate(data)  # type: ignore[operator]
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert f"{path}: {key}" in msg and text in msg, msg


def test_bad_yaml_and_non_mapping(tmp_path: Path) -> None:
    p = tmp_path / "x.scenario.yaml"
    p.write_text("groups: [\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(p)
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ScenarioError, match="expected a mapping"):
        load_scenario(p)


def test_unknown_scenario_lists_bundled() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("doorwya")
    msg = str(info.value)
    assert "doorwya" in msg
    for name in BUNDLED:
        assert name in msg
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(Path("/nonexistent/thing.scenario.yaml"))


def test_load_by_path_and_folder() -> None:
    folder = bundled_map_dir() / "hallway"
    a = load_scenario(folder / "hallway.scenario.yaml")
    b = load_scenario(folder)
    c = load_scenario(str(folder / "hallway.scenario.yaml"))
    assert a.name == b.name == c.name == "hallway"
    assert a.vectormap_path == b.vectormap_path


# ------------------------------------------------------------------------------- explicit / by path
def test_explicit_robots_list(tmp_path: Path) -> None:
    robots = [
        {"start": [-5.0, 0.0, 0.0], "goal": [5.0, 0.0]},
        {"start": [-5.0, 2.0, 0.1], "goal": [5.0, 2.0], "kind": "f110"},
        {"start": [-5.0, -2.0, 7.0], "goal": [5.0, -2.0]},
    ]
    path = _copy_scenario(tmp_path, "doorway", groups=None, robots=robots)
    sc = load_scenario(path)
    trial = sample_trial(sc, 2, None, 0)
    assert trial == [
        TrialRobot("r0", "jackal", (-5.0, 0.0, 0.0), (5.0, 0.0)),
        TrialRobot("r1", "f110", (-5.0, 2.0, 0.1), (5.0, 2.0)),
    ]
    three = sample_trial(sc, 3, "spot", 0)  # the run's kind; a robot's own kind wins
    assert [r.kind for r in three] == ["spot", "f110", "spot"]
    assert math.isclose(three[2].start[2], 7.0 - 2 * math.pi)  # θ wrapped to [−π, π]
    with pytest.raises(ScenarioError, match="4 robots asked for but the scenario lists 3"):
        sample_trial(sc, None, None, 0)  # defaults.robots is 4


@pytest.mark.parametrize(
    ("robots", "text"),
    [
        ([{"start": [-9.8, 0.0, 0.0], "goal": [5.0, 0.0]}], "robots.0.start: (-9.8, 0) is not free space"),
        ([{"start": [0.0, 3.0, 0.0], "goal": [5.0, 0.0]}], "robots.0.start: (0, 3) is not free space"),
        ([{"start": [-5.0, 0.0, 0.0], "goal": [11.0, 0.0]}], "robots.0.goal"),
        (
            [
                {"start": [-5.0, 0.0, 0.0], "goal": [5.0, 0.0]},
                {"start": [-5.0, 0.5, 0.0], "goal": [5.0, 3.0]},
            ],
            "robots.0.start: 0.5 m from robots.1.start",
        ),
        (
            [
                {"start": [-5.0, 0.0, 0.0], "goal": [5.0, 0.0]},
                {"start": [-5.0, 3.0, 0.0], "goal": [5.0, 0.2]},
            ],
            "robots.0.goal: 0.2 m from robots.1.goal",
        ),
    ],
)
def test_explicit_robots_are_checked(tmp_path: Path, robots: list[dict], text: str) -> None:
    path = _copy_scenario(tmp_path, "doorway", groups=None, robots=robots)
    with pytest.raises(ScenarioError) as info:
        sample_trial(load_scenario(path), len(robots), None, 0)
    assert text in str(info.value)


def test_map_by_relative_path(tmp_path: Path) -> None:
    shutil.copytree(bundled_map_dir() / "doorway", tmp_path / "maps" / "room")
    for f in (tmp_path / "maps" / "room").iterdir():
        f.rename(f.with_name(f.name.replace("doorway", "room")))
    (tmp_path / "maps" / "room" / "room.scenario.yaml").unlink()
    data = yaml.safe_load((bundled_map_dir() / "doorway" / "doorway.scenario.yaml").read_text())
    for ref in ("maps/room", "./maps/room/room.vectormap.txt", "maps/room/room.navigation.json"):
        data["map"] = ref
        sub = tmp_path / "scen"
        sub.mkdir(exist_ok=True)
        p = sub / "x.scenario.yaml"
        data["map"] = "../" + ref.removeprefix("./")
        p.write_text(yaml.safe_dump(data))
        sc = load_scenario(p)
        assert sc.map_name == "room" and sc.vectormap_path.parent.name == "room"
        _assert_valid_trial(sc, sample_trial(sc, 5, None, 0))
    data["map"] = "../maps/nothing"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError, match=r"x\.scenario\.yaml: map: "):
        load_scenario(p)


def test_scenario_without_map_key_uses_its_folder(tmp_path: Path) -> None:
    shutil.copytree(bundled_map_dir() / "hallway", tmp_path / "hallway")
    sc = load_scenario(tmp_path / "hallway")
    assert sc.vectormap_path == tmp_path / "hallway" / "hallway.vectormap.txt"
    (tmp_path / "hallway" / "hallway.vectormap.txt").unlink()
    with pytest.raises(ScenarioError, match="no 'map' key"):
        load_scenario(tmp_path / "hallway")


@pytest.mark.skipif(not SOCIALGYM_DOOR.is_dir(), reason="shared SocialGym maps not available")
def test_scenario_on_socialgym_door_by_path(tmp_path: Path) -> None:
    shutil.copytree(SOCIALGYM_DOOR, tmp_path / "door")
    scen = {
        "description": "SocialGym's own door files",
        "map": "door",  # not a bundled name: a folder beside the scenario file
        "zones": [{"name": "door", "polygon": [[-2, -1], [2, -1], [2, 1], [-2, 1]]}],
        "gap": {"width": 1.0, "line": [[0, -0.5], [0, 0.5]]},
        "kinds": ["jackal"],
        "groups": [{"start": {"rect": [-7, -4, -3, 4]}, "goal": {"rect": [3, -4, 7, 4]}}],
    }
    p = tmp_path / "sg-door.scenario.yaml"
    p.write_text(yaml.safe_dump(scen))
    sc = load_scenario(p)
    assert sc.map_name == "door"
    md = sc.map_data()
    robots = sample_trial(sc, 5, None, 0)
    assert len(robots) == 5
    for r in robots:
        assert r.start[0] < -2.5 and r.goal[0] > 2.5
        assert not _polyline_crosses(md.graph.plan(r.start[:2], r.goal), md.walls)


def test_seed_or_generator() -> None:
    sc = load_scenario("doorway")
    a = sample_trial(sc, 4, None, np.random.default_rng(5))
    b = sample_trial(sc, 4, None, 5)
    assert a == b
    rng = np.random.default_rng(5)
    first, second = sample_trial(sc, 4, None, rng), sample_trial(sc, 4, None, rng)
    assert first == b and second != first  # a generator is consumed
    with pytest.raises(ScenarioError, match="n_robots must be ≥ 1"):
        sample_trial(sc, 0, None, 0)


def test_doorway_lab_goals_reachable_by_f110() -> None:
    """A car leaving the gap at y = 0 heading +x reaches each goal with two opposite arcs of its minimum
    turning radius (lateral offset 2R(1 − cos φ), forward 2R sin φ) before x_goal, and parks clear of
    the far wall."""
    cfg = load_robot_config("f110")
    r_min = 1.0 / cfg.kinematics.curvature_limit()
    assert 0.5 < r_min < 0.7
    sc = load_scenario("doorway-lab")
    goals = sc.spec.groups[0].goal[0].points  # type: ignore[index]
    assert goals is not None and len(goals) == 3
    xs = sc.walls[:, [0, 2]].ravel()
    wall_face = float(xs[(xs > 0) & (xs < 0.5)].max())  # the thin wall's right face (m)
    assert math.isclose(wall_face, 0.01)
    room_xmax = float(sc.walls[:, [0, 2]].max())
    for gx, gy in goals:
        cos_phi = 1 - abs(gy) / (2 * r_min)
        assert cos_phi >= 0, f"goal y={gy} needs more than two quarter turns"
        forward = 2 * r_min * math.sqrt(1 - cos_phi**2)
        assert wall_face + forward <= gx, (
            f"goal ({gx}, {gy}) unreachable: needs {forward:.2f} m after the gap"
        )
        assert gx + cfg.footprint.length / 2 + cfg.planner.obstacle_margin < room_xmax


def test_heading_rules(tmp_path: Path) -> None:
    data = yaml.safe_load((bundled_map_dir() / "doorway" / "doorway.scenario.yaml").read_text())
    data["map"] = "doorway"
    base = data["groups"][0]
    data["groups"] = [
        {**base, "heading": "goal"},
        {**base, "heading": 4.0},
        {**base, "heading": "gap", "start": {"points": [[-5.0, 3.0], [-5.0, -3.0, 0.25]]}},
    ]
    p = tmp_path / "h.scenario.yaml"
    p.write_text(yaml.safe_dump(data))
    robots = sample_trial(load_scenario(p), 6, None, 2)
    for r in robots[0::3]:
        assert math.isclose(r.start[2], math.atan2(r.goal[1] - r.start[1], r.goal[0] - r.start[0]))
    for r in robots[1::3]:
        assert math.isclose(r.start[2], 4.0 - 2 * math.pi)
    assert {robots[2].start, robots[5].start} == {(-5.0, 3.0, math.atan2(-3.0, 5.0)), (-5.0, -3.0, 0.25)}


def test_default_heading_without_zones_faces_the_goal(tmp_path: Path) -> None:
    path = _copy_scenario(tmp_path, "doorway", zones=[], gap=None)
    data = yaml.safe_load(path.read_text())
    del data["groups"][0]["heading"]
    path.write_text(yaml.safe_dump(data))
    sc = load_scenario(path)
    assert sc.zones == () and sc.gap_line is None and sc.narrowest_passage is None
    for r in sample_trial(sc, 4, None, 0):
        assert math.isclose(r.start[2], math.atan2(r.goal[1] - r.start[1], r.goal[0] - r.start[0]))
