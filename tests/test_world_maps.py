"""Vector maps, map folders and map errors (agentd.world.vectormap / mapdata / errors)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from agentd.world import MapData, MapError, list_bundled_maps, load_map, load_navgraph, load_vectormap
from tests.shared_data import SHARED_MAPS

MAPS = SHARED_MAPS

# (folder, wall segments after dropping zero-length ones, nodes, edges). Line counts of the files:
# GDC3 has 6444 lines of which 797 are zero-length segments; door has 21 lines, 2 zero-length.
REAL_MAPS = [
    ("socialgym/door", 19, 44, 5),
    ("socialgym/hallway", 12, 44, 3),
    ("socialgym/intersection", 16, 32, 34),
    ("socialgym/round_about", 20, 32, 32),
    ("amrl/AHG2", 1270, 35, 33),
    ("amrl/GDC1", 1289, 9, 8),
    ("amrl/GDC3", 5647, 47, 86),
]


def _file_lines(path: Path) -> int:
    return sum(1 for line in path.read_text().splitlines() if line.strip())


@pytest.mark.parametrize(("folder", "n_walls", "n_nodes", "n_edges"), REAL_MAPS)
def test_real_maps_load(folder: str, n_walls: int, n_nodes: int, n_edges: int) -> None:
    m = load_map(MAPS / folder)
    name = Path(folder).name
    assert isinstance(m, MapData)
    assert m.name == name
    assert m.directory == (MAPS / folder).resolve()
    assert m.walls.shape == (n_walls, 4)
    assert m.walls.dtype == np.float64
    assert np.all(np.isfinite(m.walls))
    assert m.graph.nodes.shape == (n_nodes, 2)
    assert m.graph.edges.shape == (n_edges, 2)
    lengths = np.hypot(m.walls[:, 2] - m.walls[:, 0], m.walls[:, 3] - m.walls[:, 1])
    assert lengths.min() > 0
    raw = np.loadtxt(MAPS / folder / f"{name}.vectormap.txt", delimiter=",", ndmin=2)
    assert len(raw) == _file_lines(MAPS / folder / f"{name}.vectormap.txt")
    raw_len = np.hypot(raw[:, 2] - raw[:, 0], raw[:, 3] - raw[:, 1])
    assert np.count_nonzero(raw_len > 0) == n_walls
    np.testing.assert_array_equal(m.walls, raw[raw_len > 0])
    xmin, ymin, xmax, ymax = m.bounds()
    assert xmin < xmax and ymin < ymax
    assert xmin <= raw[:, [0, 2]].min() and xmax >= raw[:, [0, 2]].max()


def test_ahg2_counts_match_readme() -> None:
    m = load_map(MAPS / "amrl/AHG2")
    assert (len(m.walls), m.graph.num_nodes, m.graph.num_edges) == (1270, 35, 33)


def test_walls_are_read_only() -> None:
    walls = load_vectormap(MAPS / "socialgym/hallway/hallway.vectormap.txt")
    with pytest.raises(ValueError):
        walls[0, 0] = 1.0


def test_load_map_by_vectormap_file_and_navigation_file() -> None:
    by_file = load_map(MAPS / "socialgym/hallway/hallway.vectormap.txt")
    by_str = load_map(str(MAPS / "socialgym/hallway"))
    by_graph = load_map(MAPS / "socialgym/hallway/hallway.navigation.json")
    for m in (by_file, by_str, by_graph):
        assert m.name == "hallway"
        assert m.walls.shape == (12, 4)
        assert m.graph.num_nodes == 44


# ---------------------------------------------------------------------- vector-map text format
def test_comments_blank_lines_spaces_and_zero_length(tmp_path: Path) -> None:
    p = tmp_path / "t.vectormap.txt"
    p.write_text("# header comment\n\n0,0,1,0\n  1.5 ,  2 , 3,4   # trailing\n2,2,2,2\n\n-1e1, 0, 0, 0.5\n")
    walls = load_vectormap(p)
    np.testing.assert_array_equal(walls, [[0, 0, 1, 0], [1.5, 2, 3, 4], [-10, 0, 0, 0.5]])


def test_bad_number_names_file_and_line(tmp_path: Path) -> None:
    p = tmp_path / "broken.vectormap.txt"
    p.write_text("0, 0, 1, 0\n1, 1, 2, 2\n3, 3, abc, 4\n5, 5, 6, 6\n")
    with pytest.raises(MapError) as exc:
        load_vectormap(p)
    msg = str(exc.value)
    assert "broken.vectormap.txt" in msg
    assert "line 3" in msg
    assert "abc" in msg
    assert exc.value.line == 3


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf", "NaN"])
def test_non_finite_rejected(tmp_path: Path, bad: str) -> None:
    p = tmp_path / "nf.vectormap.txt"
    p.write_text(f"0, 0, 1, 0\n0, {bad}, 1, 1\n")
    with pytest.raises(MapError, match=r"nf\.vectormap\.txt: line 2: non-finite"):
        load_vectormap(p)


@pytest.mark.parametrize("line", ["1, 2, 3", "1, 2, 3, 4, 5", "1 2 3 4", "1,,2,3"])
def test_wrong_field_count_or_empty_field(tmp_path: Path, line: str) -> None:
    p = tmp_path / "wc.vectormap.txt"
    p.write_text(f"0,0,1,1\n{line}\n")
    with pytest.raises(MapError) as exc:
        load_vectormap(p)
    assert "wc.vectormap.txt" in str(exc.value)
    assert "line 2" in str(exc.value)
    assert line in str(exc.value)


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n", "1,1,1,1\n"])
def test_empty_vectormap_rejected(tmp_path: Path, text: str) -> None:
    p = tmp_path / "empty.vectormap.txt"
    p.write_text(text)
    with pytest.raises(MapError, match=r"empty\.vectormap\.txt"):
        load_vectormap(p)


def test_missing_vectormap_file(tmp_path: Path) -> None:
    with pytest.raises(MapError, match=r"nope\.vectormap\.txt: no such file"):
        load_vectormap(tmp_path / "nope.vectormap.txt")


def test_json_vectormap_with_string_numbers(tmp_path: Path) -> None:
    p = tmp_path / "j.vectormap.json"
    data = [
        {"p0": {"x": "-0.5", "y": "0.5"}, "p1": {"x": "0.5", "y": "0.5"}},
        {"p0": {"x": 1, "y": 2.5}, "p1": {"x": 3, "y": "4"}},
        {"p0": {"x": "1", "y": "1"}, "p1": {"x": "1", "y": "1"}},  # zero length: dropped
    ]
    p.write_text(json.dumps(data))
    walls = load_vectormap(p)
    np.testing.assert_array_equal(walls, [[-0.5, 0.5, 0.5, 0.5], [1, 2.5, 3, 4]])


@pytest.mark.parametrize(
    ("entry", "fragment"),
    [
        ({"p0": {"x": "a", "y": "0"}, "p1": {"x": 1, "y": 1}}, "segment 1 p0.x"),
        ({"p0": {"x": 0, "y": 0}}, "segment 1: missing point 'p1'"),
        ({"p0": {"x": 0, "y": "nan"}, "p1": {"x": 1, "y": 1}}, "segment 1 p0.y: non-finite"),
    ],
)
def test_json_vectormap_errors(tmp_path: Path, entry: dict, fragment: str) -> None:
    p = tmp_path / "bad.vectormap.json"
    p.write_text(json.dumps([{"p0": {"x": 0, "y": 0}, "p1": {"x": 1, "y": 0}}, entry]))
    with pytest.raises(MapError) as exc:
        load_vectormap(p)
    assert "bad.vectormap.json" in str(exc.value)
    assert fragment in str(exc.value)


def test_json_vectormap_syntax_error_has_line(tmp_path: Path) -> None:
    p = tmp_path / "syn.vectormap.json"
    p.write_text('[\n{"p0": {"x": 0, "y": 0},\n "p1": {"x": 1 "y": 0}}]')
    with pytest.raises(MapError, match=r"syn\.vectormap\.json: line 3: invalid JSON"):
        load_vectormap(p)


# ---------------------------------------------------------------------- map folders and names
def _copy_map(src: str, dst: Path) -> Path:
    name = Path(src).name
    dst.mkdir(parents=True)
    for f in (MAPS / src).iterdir():
        shutil.copy(f, dst / f.name.replace(name, dst.name))
    return dst


def test_missing_graph_names_expected_file(tmp_path: Path) -> None:
    d = _copy_map("socialgym/hallway", tmp_path / "corridor")
    (d / "corridor.navigation.json").unlink()
    with pytest.raises(MapError) as exc:
        load_map(d)
    assert "corridor.navigation.json" in str(exc.value)
    assert "navigation graph missing" in str(exc.value)
    with pytest.raises(MapError, match=r"corridor\.navigation\.json"):
        load_map(d / "corridor.vectormap.txt")


def test_missing_vectormap_in_folder(tmp_path: Path) -> None:
    d = tmp_path / "lonely"
    d.mkdir()
    with pytest.raises(MapError, match=r"lonely\.vectormap\.txt"):
        load_map(d)


def test_renamed_copy_loads_from_folder(tmp_path: Path) -> None:
    d = _copy_map("socialgym/door", tmp_path / "mydoor")
    m = load_map(d)
    assert m.name == "mydoor"
    assert m.graph.num_edges == 5


def test_folder_with_legacy_v1_graph(tmp_path: Path) -> None:
    d = tmp_path / "tiny"
    d.mkdir()
    (d / "tiny.vectormap.txt").write_text("-1,-1,5,-1\n5,-1,5,1\n")
    (d / "tiny.navigation.txt").write_text("0, 0.0, 0.0, 1, 1\n1, 4.0, 0.0, 1, 0\n")
    m = load_map(d)
    assert m.graph.num_edges == 1
    np.testing.assert_array_equal(m.graph.nodes, [[0, 0], [4, 0]])


def test_unknown_name_lists_bundled(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "bundled"
    _copy_map("socialgym/hallway", root / "alpha")
    _copy_map("socialgym/door", root / "beta")
    (root / "not_a_map").mkdir()  # no vectormap: not listed
    monkeypatch.setattr("agentd.world.mapdata.bundled_map_dir", lambda: root)
    monkeypatch.chdir(tmp_path)
    assert list_bundled_maps() == ["alpha", "beta"]
    assert load_map("beta").name == "beta"
    assert load_map("alpha").directory == (root / "alpha").resolve()
    with pytest.raises(MapError) as exc:
        load_map("gamma")
    msg = str(exc.value)
    assert "gamma" in msg
    assert "unknown map" in msg
    assert "alpha, beta" in msg


def test_unknown_name_with_no_bundled_maps(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("agentd.world.mapdata.bundled_map_dir", lambda: tmp_path / "nothing-here")
    monkeypatch.chdir(tmp_path)
    assert list_bundled_maps() == []
    with pytest.raises(MapError, match=r"none bundled"):
        load_map("doorway")


def test_real_bundled_maps_listed_load() -> None:
    # Bundled maps are being added concurrently; whatever is listed must load.
    for name in list_bundled_maps():
        m = load_map(name)
        assert m.name == name
        assert len(m.walls) > 0


def test_graph_loaded_alone_matches_map() -> None:
    g = load_navgraph(MAPS / "amrl/GDC1/GDC1.navigation.json")
    m = load_map(MAPS / "amrl/GDC1")
    np.testing.assert_array_equal(g.nodes, m.graph.nodes)
    np.testing.assert_array_equal(g.edges, m.graph.edges)
