"""Episode plots (matplotlib's object API rendered by Agg: no display, no global pyplot state).

:func:`plot_episode` draws one :class:`~agentd.sim.record.EpisodeRecord` in the map frame (m):
walls black, the navigation graph light grey, conflict zones translucent, each robot's base-link
trajectory in its own colour with a start marker (●), its goal (×) and its footprint rectangle at
the start, the end and faintly every ~2 s, and every new contact (the events counted by the
``collisions`` metric) as a red marker. :func:`plot_episodes` overlays up to 9 trials in a grid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure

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
