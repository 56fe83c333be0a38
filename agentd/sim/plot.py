"""Episode plots (matplotlib's object API rendered by Agg: no display, no global pyplot state).

:func:`plot_episode` draws one :class:`~agentd.sim.record.EpisodeRecord` in the map frame (m):
walls black, the navigation graph light grey, conflict zones translucent, each robot's base-link
trajectory in its own colour with a start marker (●), its goal (×) and its footprint rectangle at
the start, the end and faintly every ~2 s, and every new contact (the events counted by the
``collisions`` metric) as a red marker. :func:`plot_episodes` overlays up to 9 trials in a grid.
:func:`plot_queue` draws one episode over time: each robot's distance to the nearest conflict zone
(:func:`zone_distances`) above its speed, so that the queue at a zone, who waits where and for how
long and the gaps between successive crossings, can be read off.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure

from agentd.priority.conflict import distance_to_zone
from agentd.sim.collision import footprint_polygons
from agentd.sim.metrics import collision_events
from agentd.sim.record import EpisodeRecord

#: Seconds between the faint footprint snapshots along a trajectory.
FOOTPRINT_EVERY_S = 2.0
#: Most robots for which the legend lists ids; most subplots of :func:`plot_episodes`.
MAX_LEGEND_ROBOTS = 12
MAX_SUBPLOTS = 9


def _robot_colors(n: int) -> list[Any]:
    cmap = mpl.colormaps["tab10" if n <= 10 else "tab20" if n <= 20 else "turbo"]
    if n > 20:
        return [cmap(k / max(1, n - 1)) for k in range(n)]
    return [cmap(k) for k in range(n)]


def _zone_polygons(zones: Any) -> list[tuple[str | None, np.ndarray]]:
    """Normalise zones to ``(name, (K, 2) vertices)``.

    Accepts a mapping name → polygon, a sequence of polygons, or objects with a ``polygon`` (or
    ``vertices``) attribute and optionally ``name``; a polygon is anything convertible to (K, 2).
    """
    if zones is None:
        return []
    items: list[tuple[str | None, Any]]
    if isinstance(zones, Mapping):
        items = [(str(k), v) for k, v in zones.items()]
    else:
        items = [(None, z) for z in zones]
    out: list[tuple[str | None, np.ndarray]] = []
    for name, z in items:
        poly = z
        for attr in ("polygon", "vertices"):
            if hasattr(z, attr):
                poly = getattr(z, attr)
                break
        if name is None and hasattr(z, "name"):
            name = str(z.name)
        if hasattr(poly, "exterior"):  # shapely-like
            poly = np.asarray(poly.exterior.coords)
        arr = np.asarray(poly, dtype=float).reshape(-1, 2)
        if len(arr) >= 3:
            out.append((name, arr))
    return out


def _graph_segments(graph: Any) -> np.ndarray:
    """Navigation-graph edges as (E, 4) segments from a NavGraph (``edge_segments()``), an array,
    or a networkx graph whose nodes carry ``pos``/``xy``/``loc`` (tuple or ``{"x":.., "y":..}``)."""
    if graph is None:
        return np.zeros((0, 4))
    if hasattr(graph, "edge_segments"):
        return np.asarray(graph.edge_segments(), dtype=float).reshape(-1, 4)
    if hasattr(graph, "nodes") and hasattr(graph, "edges") and callable(getattr(graph, "edges", None)):

        def xy(node: Any) -> tuple[float, float]:
            data = graph.nodes[node]
            for key in ("pos", "xy", "loc"):
                if key in data:
                    v = data[key]
                    if isinstance(v, Mapping):
                        return float(v["x"]), float(v["y"])
                    return float(v[0]), float(v[1])
            raise ValueError(f"graph node {node!r} has no position (pos/xy/loc)")

        return np.array([[*xy(a), *xy(b)] for a, b in graph.edges()], dtype=float).reshape(-1, 4)
    return np.asarray(graph, dtype=float).reshape(-1, 4)


def draw_episode(
    ax: Axes,
    rec: EpisodeRecord,
    walls: np.ndarray | None = None,
    zones: Any = None,
    title: str | None = None,
    graph: Any = None,
    legend: bool = True,
) -> None:
    """Draw one episode into ``ax`` (see the module docstring). ``walls`` default to ``rec.walls``."""
    walls = np.asarray(rec.walls if walls is None else walls, dtype=float).reshape(-1, 4)
    segs = _graph_segments(graph)
    if len(segs):
        ax.add_collection(
            LineCollection(segs.reshape(-1, 2, 2), colors="0.75", linewidths=0.8, zorder=1, linestyles=":")
        )
    for name, poly in _zone_polygons(zones):
        ax.fill(poly[:, 0], poly[:, 1], color="tab:orange", alpha=0.15, zorder=0, lw=0)
        if name:
            c = poly.mean(axis=0)
            ax.text(c[0], c[1], name, fontsize=7, color="tab:orange", ha="center", va="center", zorder=1)
    if len(walls):
        ax.add_collection(LineCollection(walls.reshape(-1, 2, 2), colors="black", linewidths=1.2, zorder=2))

    poses = np.asarray(rec.poses, dtype=float)
    goals = np.asarray(rec.goals, dtype=float).reshape(-1, 2)
    n = rec.n_robots
    colors = _robot_colors(n)
    t_len = poses.shape[0]
    every = max(1, round(FOOTPRINT_EVERY_S / rec.dt)) if rec.dt > 0 else t_len
    snap = np.arange(0, t_len, every)
    polys = footprint_polygons(poses, rec.footprints) if t_len else np.zeros((0, n, 4, 2))
    for i in range(n):
        col = colors[i]
        path = poses[:, i, :2]
        ax.plot(path[:, 0], path[:, 1], color=col, lw=1.3, zorder=3, label=rec.robot_ids[i])
        if t_len:
            ax.plot(*path[0], marker="o", ms=5, color=col, zorder=4, mec="white", mew=0.5)
            faint = [polys[t, i] for t in snap if 0 < t < t_len - 1]
            if faint:
                ax.add_collection(
                    PolyCollection(faint, facecolors="none", edgecolors=[col], alpha=0.25, lw=0.6)
                )
            ends = [polys[0, i], polys[-1, i]]
            ax.add_collection(PolyCollection(ends, facecolors=[col], edgecolors=[col], alpha=0.35, lw=0.8))
        ax.plot(*goals[i], marker="x", ms=7, mew=1.8, color=col, zorder=4)

    events = collision_events(rec) if t_len else []
    if events:
        ex = [e.x for e in events]
        ey = [e.y for e in events]
        ax.scatter(ex, ey, s=40, c="red", marker="X", zorder=5, label=f"contacts ({len(events)})")

    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=9)
    if legend and (n <= MAX_LEGEND_ROBOTS or events):
        handles, labels = ax.get_legend_handles_labels()
        if n > MAX_LEGEND_ROBOTS:  # only the contacts entry
            handles, labels = handles[n:], labels[n:]
        if handles:
            ax.legend(handles, labels, fontsize=6, loc="best", framealpha=0.7)


def _new_figure(figsize: tuple[float, float]) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)  # render with Agg whatever the session's pyplot backend is
    return fig


def _save(fig: Figure, out_png: str | Path) -> Path:
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    return out


def plot_episode(
    rec: EpisodeRecord,
    walls: np.ndarray | None,
    out_png: str | Path,
    zones: Any = None,
    title: str | None = None,
    graph: Any = None,
) -> Path:
    """Plot one episode to ``out_png`` (PNG) and return its path.

    ``walls`` (M, 4) segments (m; None: ``rec.walls``); ``zones``: a mapping name → polygon (K, 2),
    a sequence of polygons, or zone objects with ``polygon``/``vertices`` (and ``name``); ``graph``:
    a NavGraph (``edge_segments()``), an (E, 4) array or a networkx graph with node positions.
    """
    fig = _new_figure((7, 6))
    ax = fig.subplots()
    draw_episode(ax, rec, walls, zones=zones, title=title, graph=graph)
    return _save(fig, out_png)


def plot_episodes(
    recs: Sequence[EpisodeRecord],
    walls: np.ndarray | None,
    out_png: str | Path,
    zones: Any = None,
    titles: Sequence[str] | None = None,
    graph: Any = None,
    suptitle: str | None = None,
) -> Path:
    """Plot up to 9 episodes (the first ones of ``recs``) side by side in a grid; one PNG.

    Arguments as for :func:`plot_episode`; ``titles`` one per episode (default: trial number, end
    reason), ``suptitle`` over the whole figure.
    """
    recs = list(recs)[:MAX_SUBPLOTS]
    if not recs:
        raise ValueError("no episodes to plot")
    k = len(recs)
    ncols = min(3, k)
    nrows = math.ceil(k / ncols)
    fig = _new_figure((4.2 * ncols, 3.8 * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for idx, ax in enumerate(axes.ravel()):
        if idx >= k:
            ax.set_axis_off()
            continue
        rec = recs[idx]
        title = titles[idx] if titles is not None and idx < len(titles) else f"trial {idx} ({rec.ended_by})"
        draw_episode(ax, rec, walls, zones=zones, title=title, graph=graph, legend=idx == 0)
    if suptitle:
        fig.suptitle(suptitle)
    return _save(fig, out_png)


@dataclass(frozen=True, eq=False)
class _Polygon:
    """A zone polygon (K, 2) for the zone geometry of ``agentd.priority.conflict``."""

    polygon: np.ndarray


def zone_distances(rec: EpisodeRecord, zones: Any) -> np.ndarray:
    """(T, N) distance (m) from every robot's base link to the nearest conflict zone at every
    recorded step: 0 inside a zone, +inf when there are no zones. ``zones`` as for
    :func:`plot_episode`."""
    xy = np.asarray(rec.poses, dtype=float)[..., :2]
    t_len, n = xy.shape[:2]
    best = np.full(t_len * n, np.inf)
    for _, poly in _zone_polygons(zones):
        best = np.minimum(best, distance_to_zone(_Polygon(poly), xy.reshape(-1, 2)))
    return best.reshape(t_len, n)


def plot_queue(rec: EpisodeRecord, out_png: str | Path, zones: Any, title: str | None = None) -> Path:
    """Plot one episode over time to ``out_png``: above, every robot's distance to the nearest
    conflict zone (m; 0 while it is inside, :func:`zone_distances`), with a dot where it first
    enters one; below, its speed (m/s). Flat stretches above are robots waiting at a stop line;
    the dots are the crossings, so their spacing is the headway the zone is used at."""
    dist = zone_distances(rec, zones)
    if not np.isfinite(dist).any():
        raise ValueError("no conflict zones to measure the queue against")
    t = np.arange(dist.shape[0]) * rec.dt
    speeds = np.asarray(rec.speeds, dtype=float)
    colors = _robot_colors(rec.n_robots)
    fig = _new_figure((8, 6))
    top, bottom = fig.subplots(2, 1, sharex=True)
    for i, rid in enumerate(rec.robot_ids):
        top.plot(t, dist[:, i], color=colors[i], lw=1.2, label=rid)
        inside = np.flatnonzero(dist[:, i] == 0.0)
        if inside.size:
            top.plot(t[inside[0]], 0.0, "o", color=colors[i], ms=5, mec="white", mew=0.5)
        bottom.plot(t, speeds[: len(t), i], color=colors[i], lw=0.9)
    top.set_ylabel("distance to the zone (m)")
    top.set_ylim(bottom=-0.1)
    bottom.set_ylabel("speed (m/s)")
    bottom.set_xlabel("t (s)")
    if rec.n_robots <= MAX_LEGEND_ROBOTS:
        top.legend(fontsize=6, ncol=5, loc="upper right", framealpha=0.7)
    if title:
        top.set_title(title, fontsize=9)
    return _save(fig, out_png)
