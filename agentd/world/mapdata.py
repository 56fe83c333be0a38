"""A map = walls (vector map) + navigation graph, loaded by bundled name or by path.

Folder convention (UT AMRL's): ``<dir>/<name>/<name>.vectormap.txt`` and
``<dir>/<name>/<name>.navigation.json`` (or the legacy ``<name>.navigation.txt``). Coordinates are
metres in the map frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agentd.resources import bundled_map_dir
from agentd.world.errors import MapError
from agentd.world.navgraph import NavGraph, load_navgraph
from agentd.world.vectormap import load_vectormap

_VECTORMAP_SUFFIXES = (".vectormap.txt", ".vectormap.json")
_NAVGRAPH_SUFFIXES = (".navigation.json", ".navigation.txt")


@dataclass(frozen=True, eq=False)
class MapData:
    """A loaded map.

    Attributes:
        name: the map's name (folder / file stem, e.g. ``"AHG2"``).
        walls: ``(M, 4)`` read-only wall segments ``x1, y1, x2, y2`` (m, map frame).
        graph: the navigation graph (m, map frame).
        directory: the folder the files came from, or ``None`` for an in-memory map.
    """

    name: str
    walls: np.ndarray
    graph: NavGraph
    directory: Path | None

    def bounds(self) -> tuple[float, float, float, float]:
        """Axis-aligned bounds ``(xmin, ymin, xmax, ymax)`` (m, map frame) of walls and graph nodes."""
        xs = np.concatenate([self.walls[:, 0], self.walls[:, 2], self.graph.nodes[:, 0]])
        ys = np.concatenate([self.walls[:, 1], self.walls[:, 3], self.graph.nodes[:, 1]])
        return float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())


def _find_vectormap(folder: Path, stem: str) -> Path | None:
    for suffix in _VECTORMAP_SUFFIXES:
        p = folder / f"{stem}{suffix}"
        if p.is_file():
            return p
    return None


def list_bundled_maps() -> list[str]:
    """Sorted names of the bundled maps: sub-folders of the bundled map folder that hold a
    ``<name>.vectormap.txt`` (or ``.vectormap.json``). Empty when there are none."""
    root = bundled_map_dir()
    if not root.is_dir():
        return []
    return sorted(d.name for d in root.iterdir() if d.is_dir() and _find_vectormap(d, d.name) is not None)


def _strip_suffix(name: str, suffixes: tuple[str, ...]) -> str | None:
    low = name.lower()
    for s in suffixes:
        if low.endswith(s):
            return name[: -len(s)]
    return None


def _load_pair(name: str, vectormap: Path) -> MapData:
    folder = vectormap.parent
    graph_path = next(
        (folder / f"{name}{s}" for s in _NAVGRAPH_SUFFIXES if (folder / f"{name}{s}").is_file()), None
    )
    if graph_path is None:
        raise MapError(
            folder / f"{name}{_NAVGRAPH_SUFFIXES[0]}",
            f"navigation graph missing for map {name!r} "
            f"(expected this file, or {name}{_NAVGRAPH_SUFFIXES[1]})",
        )
    walls = load_vectormap(vectormap)
    graph = load_navgraph(graph_path)
    return MapData(name=name, walls=walls, graph=graph, directory=folder.resolve())


def _load_dir(folder: Path) -> MapData:
    name = folder.resolve().name
    vm = _find_vectormap(folder, name)
    if vm is None:
        raise MapError(
            folder / f"{name}{_VECTORMAP_SUFFIXES[0]}", f"map folder {str(folder)!r} has no vector map"
        )
    return _load_pair(name, vm)


def _load_path(p: Path) -> MapData:
    if p.is_dir():
        return _load_dir(p)
    if p.is_file():
        stem = _strip_suffix(p.name, _VECTORMAP_SUFFIXES)
        if stem is None:
            graph_stem = _strip_suffix(p.name, _NAVGRAPH_SUFFIXES)
            if graph_stem is None:
                raise MapError(
                    p, "not a map: expected a map folder, a .vectormap.txt or a .navigation.json file"
                )
            vm = _find_vectormap(p.parent, graph_stem)
            if vm is None:
                raise MapError(p.parent / f"{graph_stem}{_VECTORMAP_SUFFIXES[0]}", "vector map missing")
            return _load_pair(graph_stem, vm)
        return _load_pair(stem, p)
    raise MapError(p, "no such map file or folder")


def load_map(name_or_path: str | Path) -> MapData:
    """Load a map by bundled name, folder path, or path to its ``.vectormap.txt``.

    * ``str`` without a path separator that names a bundled map → that map;
    * a folder ``<dir>/<name>/`` holding ``<name>.vectormap.txt`` and ``<name>.navigation.json``
      (or ``.navigation.txt``);
    * a ``<name>.vectormap.txt`` (or ``.json``) file, with ``<name>.navigation.json`` beside it
      (a ``<name>.navigation.json`` path works too).

    Raises:
        MapError: unknown name (the message lists the bundled maps), missing vector map or
            navigation graph (names the expected file), or any error in the files themselves.
    """
    if isinstance(name_or_path, str):
        text = name_or_path.strip()
        is_plain_name = bool(text) and "/" not in text and "\\" not in text and text not in (".", "..")
        if is_plain_name:
            folder = bundled_map_dir() / text
            vm = _find_vectormap(folder, text) if folder.is_dir() else None
            if vm is not None:
                return _load_pair(text, vm)
        p = Path(text)
        if p.exists():
            return _load_path(p)
        names = list_bundled_maps()
        listed = ", ".join(names) if names else "(none bundled)"
        raise MapError(
            text, f"unknown map: not a bundled map name nor an existing path; bundled maps: {listed}"
        )
    return _load_path(Path(name_or_path))
