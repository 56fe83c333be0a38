"""Episode plots: files are written and are not blank."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from agentd.core.types import Footprint
from agentd.sim.plot import plot_episode, plot_episodes, plot_queue, zone_distances
from agentd.sim.record import EpisodeRecord

DT = 0.025
WALLS = np.array(
    [[-5, -3, 5, -3], [5, -3, 5, 3], [5, 3, -5, 3], [-5, 3, -5, -3], [0, -3, 0, -0.5], [0, 0.5, 0, 3]]
)


def _rec(n: int = 3, collide: bool = False, steps: int = 200) -> EpisodeRecord:
    t = np.linspace(0.0, 1.0, steps + 1)[:, None]
    start = np.column_stack([np.full(n, -4.0), np.linspace(-2, 2, n)])
    goal = np.column_stack([np.full(n, 4.0), np.linspace(2, -2, n)])
    xy = start + (goal - start) * t[..., None]
    if collide and n >= 2:
        xy[100:105, 1] = xy[100:105, 0] + [0.2, 0.0]
    th = np.broadcast_to(np.arctan2(*(goal - start)[:, ::-1].T), xy.shape[:2])
    poses = np.concatenate([xy, th[..., None]], axis=-1)
    return EpisodeRecord(
        dt=DT,
        robot_ids=[f"r{i}" for i in range(n)],
        footprints=[Footprint(0.5, 0.4, 0.1)] * n,
        goals=goal,
        poses=poses,
        speeds=np.full((steps + 1, n), 1.0),
        walls=WALLS,
        time_limit=75.0,
        ended_by="all_arrived",
    )


def _check_png(path: Path) -> None:
    assert path.exists() and path.stat().st_size > 1000
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert float(img[..., :3].std()) > 0.01  # not a uniform canvas


def test_plot_episode_writes_nonuniform_png(tmp_path: Path) -> None:
    out = plot_episode(_rec(collide=True), WALLS, tmp_path / "sub" / "ep.png", title="doorway, 3 robots")
    _check_png(out)


def test_plot_episode_with_zones_graph_and_many_robots(tmp_path: Path) -> None:
    zones = {"door": np.array([[-2, -1], [2, -1], [2, 1], [-2, 1]])}
    graph = np.array([[-4, 0, 0, 0], [0, 0, 4, 0]], dtype=float)
    out = plot_episode(_rec(n=15), None, tmp_path / "many.png", zones=zones, graph=graph)
    _check_png(out)
    out2 = plot_episode(_rec(n=2), WALLS, tmp_path / "seq.png", zones=[zones["door"]])
    _check_png(out2)


def test_plot_episode_shows_something_beyond_walls(tmp_path: Path) -> None:
    """The trajectories make a difference to the picture (the plot is not just the map)."""
    rec = _rec(n=3)
    a = mpimg.imread(plot_episode(rec, WALLS, tmp_path / "a.png"))
    b = mpimg.imread(plot_episode(rec, WALLS, tmp_path / "b.png"))
    np.testing.assert_array_equal(a, b)  # deterministic
    empty = _rec(n=1, steps=1)
    c = mpimg.imread(plot_episode(empty, WALLS, tmp_path / "c.png"))
    assert a.shape == c.shape and not np.array_equal(a, c)


def test_plot_episodes_grid(tmp_path: Path) -> None:
    recs = [_rec(n=2 + k % 3, collide=k == 1) for k in range(11)]  # more than 9: only 9 drawn
    out = plot_episodes(recs, WALLS, tmp_path / "grid.png", suptitle="trials")
    _check_png(out)
    img = mpimg.imread(out)
    one = mpimg.imread(plot_episodes(recs[:1], WALLS, tmp_path / "one.png"))
    assert img.shape[1] > one.shape[1]  # three columns wider than one
    with pytest.raises(ValueError):
        plot_episodes([], WALLS, tmp_path / "none.png")


def test_zone_distances_are_zero_inside_and_euclidean_outside() -> None:
    """The robots of _rec drive from x = -4 to x = 4 in 1 s; the zone is the band |x| ≤ 1."""
    rec = _rec(n=3, steps=200)
    zone = np.array([[-1.0, -5.0], [1.0, -5.0], [1.0, 5.0], [-1.0, 5.0]])
    d = zone_distances(rec, [zone])
    assert d.shape == (201, 3)
    x = rec.poses[..., 0]
    np.testing.assert_allclose(d, np.maximum(np.abs(x) - 1.0, 0.0), atol=1e-9)
    assert (d[(np.abs(x) < 1.0)] == 0.0).all()
    # two zones: the nearer counts; none: no distance at all
    d2 = zone_distances(rec, [zone, zone + np.array([3.5, 0.0])])
    assert (d2 <= d).all() and (d2 < d).any()
    assert np.isinf(zone_distances(rec, [])).all()


def test_plot_queue_writes_a_png_and_needs_a_zone(tmp_path: Path) -> None:
    rec = _rec(n=4)
    zone = np.array([[-1.0, -5.0], [1.0, -5.0], [1.0, 5.0], [-1.0, 5.0]])
    _check_png(plot_queue(rec, tmp_path / "q.png", [zone], title="doorway, 4 robots"))
    with pytest.raises(ValueError, match="no conflict zones"):
        plot_queue(rec, tmp_path / "none.png", [])
