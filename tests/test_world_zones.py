"""Conflict zones: polygons, free-width measurement, derived junction and passage zones, plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agentd.world import (
    ConflictZone,
    MapData,
    NavGraph,
    cast_rays,
    derive_zones,
    free_width,
    load_map,
    narrow_threshold,
    plot_zones,
)
from agentd.world.zones import clip_to_box
from tests.shared_data import SHARED_MAPS

MAPS = SHARED_MAPS
JACKAL_WIDTH = 0.43  # m


def _zones_by_kind(zones: list[ConflictZone], kind: str) -> list[ConflictZone]:
    return [z for z in zones if z.kind == kind]


# ---------------------------------------------------------------------- ConflictZone
def test_zone_contains_and_centroid() -> None:
    z = ConflictZone("box", np.array([[0, 0], [4, 0], [4, 2], [0, 2]]), "manual")
    assert z.contains([1, 1])
    assert z.contains((4, 1))  # boundary inclusive
    assert not z.contains([5, 1])
    assert not z.contains([-0.01, 1])
    np.testing.assert_allclose(z.centroid, [2, 1])
    assert z.area == pytest.approx(8)
    assert z.bbox() == (0, 0, 4, 2)
    got = z.contains_many([[1, 1], [5, 1], [3.9, 1.9], [2, -1], [0, 0]])
    np.testing.assert_array_equal(got, [True, False, True, False, True])
    with pytest.raises(ValueError):
        z.contains([[1, 1], [2, 2]])


def test_zone_concave_polygon() -> None:
    # an L shape: the notch (3, 3) is outside
    z = ConflictZone("L", [[0, 0], [4, 0], [4, 2], [2, 2], [2, 4], [0, 4]], "manual")
    np.testing.assert_array_equal(z.contains_many([[1, 3], [3, 1], [3, 3]]), [True, True, False])
    assert z.area == pytest.approx(12)
    np.testing.assert_allclose(z.centroid, [5 / 3, 5 / 3])


def test_zone_equality_and_immutability() -> None:
    a = ConflictZone("z", [[0, 0], [1, 0], [0, 1]], "junction")
    b = ConflictZone("z", np.array([[0, 0], [1, 0], [0, 1]], dtype=float), "junction")
    c = ConflictZone("z", [[0, 0], [1, 0], [0, 2]], "junction")
    assert a == b and hash(a) == hash(b)
    assert a != c
    with pytest.raises(ValueError):
        a.polygon[0, 0] = 3.0
    with pytest.raises(ValueError):
        ConflictZone("bad", [[0, 0], [1, 1]], "junction")


def test_clip_to_box() -> None:
    sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    clipped = clip_to_box(sq, (0, 0, 5, 5))
    z = ConflictZone("c", clipped, "x")
    assert z.area == pytest.approx(1.0)
    assert clipped.min() >= 0


# ---------------------------------------------------------------------- measuring free width
def test_cast_rays_and_free_width_in_a_corridor() -> None:
    walls = np.array([[-5, 1, 5, 1], [-5, -0.5, 5, -0.5]], dtype=float)
    d = cast_rays(walls, [[0, 0], [0, 0], [0, 0]], [[0, 1], [0, -1], [1, 0]], max_range=10)
    np.testing.assert_allclose(d, [1.0, 0.5, 10.0])
    w, left, right = free_width(walls, [[0, 0], [6, 0]], [[1, 0], [1, 0]])
    np.testing.assert_allclose(left, [1.0, 10.0])
    np.testing.assert_allclose(right, [0.5, 10.0])
    np.testing.assert_allclose(w, [1.5, 10.0])


def test_free_width_sees_gap_in_single_line_wall() -> None:
    # a thin wall at x = 0 with a 0.8 m gap; the perpendicular rays at x = 0 run along the wall
    walls = np.array([[0, 0.4, 0, 5], [0, -0.4, 0, -5]], dtype=float)
    pts, tans = [[0.0, 0.0]], [[1.0, 0.0]]
    w_rays, _, _ = free_width(walls, pts, tans)
    assert w_rays[0] == pytest.approx(10.0)  # the plain rays miss it...
    w, left, right = free_width(walls, pts, tans, window=0.125)
    assert w[0] == pytest.approx(0.8)  # ...the wall end points do not
    assert left[0] == pytest.approx(0.4) and right[0] == pytest.approx(0.4)


def test_narrow_threshold() -> None:
    assert narrow_threshold(0.43, 0.1) == pytest.approx(2 * (0.43 + 0.2))


# ---------------------------------------------------------------------- real maps
def test_intersection_has_zone_near_centre() -> None:
    m = load_map(MAPS / "socialgym/intersection")
    zones = derive_zones(m, JACKAL_WIDTH, 0.1)
    assert zones
    junctions = _zones_by_kind(zones, "junction")
    # the four hub nodes 26..29 sit at the mouths of the 4 m central square
    assert sorted(z.name for z in junctions) == ["junction-26", "junction-27", "junction-28", "junction-29"]
    assert any(z.contains([0.0, 0.0]) or np.hypot(*z.centroid) < 2.5 for z in zones)
    for z in junctions:
        x0, y0, x1, y1 = z.bbox()
        assert 3.0 <= x1 - x0 <= 6.0 and 3.0 <= y1 - y0 <= 6.0  # sized by the 4 m corridors
    assert not _zones_by_kind(zones, "passage")  # 4 m corridors are wide for a Jackal


def test_hallway_corridor_is_a_narrow_passage() -> None:
    m = load_map(MAPS / "socialgym/hallway")
    # the hallway corridor: walls y = ±0.5 for x in [-3, 3] (1.0 m wide, 6 m long)
    assert narrow_threshold(JACKAL_WIDTH, 0.1) > 1.0
    zones = derive_zones(m, JACKAL_WIDTH, 0.1)
    passages = _zones_by_kind(zones, "passage")
    assert len(passages) == 1
    (z,) = passages
    assert z.name.startswith("passage-")
    along = [[x, 0.0] for x in np.linspace(-2.8, 2.8, 15)]
    assert z.contains_many(along).all()
    assert not z.contains([0.0, 0.8])  # beyond the corridor wall
    assert not z.contains([-6.0, 0.0]) and not z.contains([6.0, 0.0])  # in the rooms
    x0, y0, x1, y1 = z.bbox()
    assert x1 - x0 == pytest.approx(8.0, abs=0.5)  # 6 m corridor + ~1 m each end
    assert y1 - y0 == pytest.approx(1.0, abs=0.05)  # the measured width
    assert not _zones_by_kind(zones, "junction")  # no node of degree >= 3 in that graph


def test_hallway_not_narrow_for_small_threshold() -> None:
    m = load_map(MAPS / "socialgym/hallway")
    assert narrow_threshold(JACKAL_WIDTH, 0.0) < 1.0
    assert not _zones_by_kind(derive_zones(m, JACKAL_WIDTH, 0.0), "passage")


def test_door_gap_is_a_narrow_passage() -> None:
    m = load_map(MAPS / "socialgym/door")
    zones = derive_zones(m, JACKAL_WIDTH, 0.1)
    passages = _zones_by_kind(zones, "passage")
    assert any(z.contains([0.0, 0.0]) for z in passages)
    assert [z.name for z in _zones_by_kind(zones, "junction")] == ["junction-20"]
    j = _zones_by_kind(zones, "junction")[0]
    assert j.contains(m.graph.nodes[20])
    assert j.bbox()[2] <= -0.4  # stops at the door wall (x = -0.5)


def test_ahg2_zones_deterministic_and_inside_bounds() -> None:
    m = load_map(MAPS / "amrl/AHG2")
    z1 = derive_zones(m, JACKAL_WIDTH, 0.15)
    z2 = derive_zones(load_map(MAPS / "amrl/AHG2"), JACKAL_WIDTH, 0.15)
    assert z1 == z2
    assert len(z1) > 0
    names = [z.name for z in z1]
    assert len(set(names)) == len(names)
    hubs = np.flatnonzero(m.graph.degrees >= 3)
    assert sorted(z.name for z in _zones_by_kind(z1, "junction")) == sorted(f"junction-{h}" for h in hubs)
    xmin, ymin, xmax, ymax = m.bounds()
    for z in z1:
        assert z.kind in ("junction", "passage")
        assert z.area > 0
        assert np.all(z.polygon[:, 0] >= xmin - 1e-9) and np.all(z.polygon[:, 0] <= xmax + 1e-9)
        assert np.all(z.polygon[:, 1] >= ymin - 1e-9) and np.all(z.polygon[:, 1] <= ymax + 1e-9)
        x0, y0, x1, y1 = z.bbox()
        if z.kind == "junction":
            assert max(x1 - x0, y1 - y0) <= 6.0 + 1e-9
    # the two slow (0.5 m/s) edges 7-8 and 17-18 go through doors narrower than 1.46 m
    passages = _zones_by_kind(z1, "passage")
    for a, b in ((7, 8), (17, 18)):
        mid = (m.graph.nodes[a] + m.graph.nodes[b]) / 2
        assert any(z.contains(mid) for z in passages), (a, b)


def test_wider_robot_gives_more_passages() -> None:
    m = load_map(MAPS / "amrl/AHG2")
    narrow = _zones_by_kind(derive_zones(m, JACKAL_WIDTH, 0.15), "passage")
    wide = _zones_by_kind(derive_zones(m, 0.8, 0.15), "passage")
    assert len(wide) > len(narrow)


def test_synthetic_corridor_merges_samples_and_extends() -> None:
    # a 1 m corridor from x = 2 to x = 8, with a 0.3 m break in its top wall at x = 5
    walls = np.array(
        [[2, 0.5, 4.85, 0.5], [5.15, 0.5, 8, 0.5], [2, -0.5, 8, -0.5], [-1, -5, 11, -5], [-1, 5, 11, 5]],
        dtype=float,
    )
    g = NavGraph.from_arrays([[0, 0], [10, 0]], [[0, 1]])
    m = MapData("synthetic", walls, g, None)
    assert not derive_zones(m, 0.4, 0.05)  # threshold 1.0 m: a 1.0 m corridor is not below it
    zones = derive_zones(m, 0.45, 0.05)  # threshold 1.1 m
    assert [z.name for z in zones] == ["passage-0-0"]  # the wide sample at the break is merged over
    x0, y0, x1, y1 = zones[0].bbox()
    assert x0 == pytest.approx(1.0, abs=0.3) and x1 == pytest.approx(9.0, abs=0.3)
    assert y0 == pytest.approx(-0.5) and y1 == pytest.approx(0.5)


def test_derive_zones_rejects_bad_widths() -> None:
    m = load_map(MAPS / "socialgym/hallway")
    with pytest.raises(ValueError):
        derive_zones(m, 0.0, 0.1)
    with pytest.raises(ValueError):
        derive_zones(m, 0.43, -0.1)


def test_plot_zones_writes_png(tmp_path: Path) -> None:
    m = load_map(MAPS / "socialgym/door")
    zones = derive_zones(m, JACKAL_WIDTH, 0.1)
    out = plot_zones(m, zones, tmp_path / "sub" / "z.png")
    assert out == tmp_path / "sub" / "z.png"
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def _room(extra: list[list[float]] | None = None) -> np.ndarray:
    walls = [[0, 0, 6, 0], [6, 0, 6, 4], [6, 4, 0, 4], [0, 4, 0, 0]]
    return np.array(walls + (extra or []), dtype=float)


def test_dead_end_in_a_room_corner_is_not_a_passage() -> None:
    # an edge from the room centre diagonally to a leaf node 0.3 m from the corner (0, 0)
    g = NavGraph.from_arrays([[3, 2], [0.25, 0.2]], [[0, 1]])
    m = MapData("corner", _room(), g, None)
    assert not _zones_by_kind(derive_zones(m, 0.43, 0.1), "passage")


def test_dead_end_narrow_corridor_is_a_passage_not_extended_past_leaf() -> None:
    # a 0.9 m wide, 1.5 m deep alcove at the right wall, y in [1.55, 2.45]; leaf node at its far end
    alcove = [[6, 1.55, 7.5, 1.55], [6, 2.45, 7.5, 2.45], [7.5, 1.55, 7.5, 2.45]]
    walls = _room(alcove)
    walls[1] = [6, 0, 6, 1.55]
    walls = np.vstack([walls, [[6, 2.45, 6, 4]]])
    g = NavGraph.from_arrays([[3, 2], [7.3, 2]], [[0, 1]])
    m = MapData("alcove", walls, g, None)
    (z,) = _zones_by_kind(derive_zones(m, 0.43, 0.1), "passage")
    assert z.contains([6.75, 2.0])
    x0, y0, x1, y1 = z.bbox()
    assert x1 == pytest.approx(7.3)  # stops at the leaf node
    assert x0 == pytest.approx(5.0, abs=0.3)  # extended ~1 m into the room
    assert y1 - y0 == pytest.approx(0.9)
