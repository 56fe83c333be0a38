"""Vector maps (wall segments) in UT AMRL's formats.

``<name>.vectormap.txt``: one wall segment a line, ``x1, y1, x2, y2`` in metres in the map frame
(commas, optional spaces). Blank lines and ``#`` comments (whole-line or trailing) are skipped.

``<name>.vectormap.json`` (the JSON twin written by vector_display / SocialGym):
``[{"p0": {"x": .., "y": ..}, "p1": {"x": .., "y": ..}}, ...]``; the numbers may be strings.

Both load into an ``(M, 4)`` float64 array of ``x1, y1, x2, y2`` rows (metres, map frame).
Zero-length segments (length ≤ :data:`MIN_SEGMENT_LENGTH`) are dropped; duplicate segments are kept.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from agentd.world.errors import MapError, json_float

#: Segments shorter than this (metres) are dropped as degenerate.
MIN_SEGMENT_LENGTH = 1e-9


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MapError(path, "no such file") from None
    except IsADirectoryError:
        raise MapError(path, "is a directory, expected a vector-map file") from None
    except UnicodeDecodeError as exc:
        raise MapError(path, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise MapError(path, f"cannot read: {exc.strerror or exc}") from None


def _parse_txt(path: Path, text: str) -> np.ndarray:
    rows: list[tuple[float, float, float, float]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = [f.strip() for f in line.split(",")]
        if len(fields) != 4:
            raise MapError(
                path,
                f"expected 4 comma-separated numbers 'x1, y1, x2, y2', got {len(fields)}: {raw!r}",
                lineno,
            )
        values: list[float] = []
        for f in fields:
            try:
                v = float(f)
            except ValueError:
                raise MapError(path, f"not a number: {f!r} in {raw!r}", lineno) from None
            if not math.isfinite(v):
                raise MapError(path, f"non-finite coordinate {f!r} in {raw!r}", lineno)
            values.append(v)
        rows.append((values[0], values[1], values[2], values[3]))
    if not rows:
        raise MapError(path, "empty vector map: no wall segments")
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4)


def _json_number(path: Path, value: Any, where: str) -> float:
    return json_float(path, value, where, "coordinate")


def _parse_json(path: Path, text: str) -> np.ndarray:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MapError(path, f"invalid JSON: {exc.msg} (column {exc.colno})", exc.lineno) from None
    if not isinstance(data, list):
        raise MapError(path, f"expected a JSON list of segments, got {type(data).__name__}")
    rows: list[tuple[float, float, float, float]] = []
    for i, seg in enumerate(data):
        coords: list[float] = []
        for key in ("p0", "p1"):
            pt = seg.get(key) if isinstance(seg, dict) else None
            if not isinstance(pt, dict):
                raise MapError(path, f"segment {i}: missing point {key!r} ({{'x': .., 'y': ..}})")
            for axis in ("x", "y"):
                if axis not in pt:
                    raise MapError(path, f"segment {i}: point {key!r} has no {axis!r}")
                coords.append(_json_number(path, pt[axis], f"segment {i} {key}.{axis}"))
        rows.append((coords[0], coords[1], coords[2], coords[3]))
    if not rows:
        raise MapError(path, "empty vector map: no wall segments")
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4)


def drop_degenerate(segments: np.ndarray) -> np.ndarray:
    """Return ``segments`` (``(M, 4)``, metres) without the zero-length ones."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    return seg[length > MIN_SEGMENT_LENGTH]


def load_vectormap(path: str | Path) -> np.ndarray:
    """Load wall segments from a ``.vectormap.txt`` (or ``.vectormap.json``) file.

    Returns:
        ``(M, 4)`` float64 array, one row ``x1, y1, x2, y2`` per non-degenerate segment, in metres in
        the map frame, in file order. The array is read-only.

    Raises:
        MapError: the file is missing, empty, or a line / entry is malformed (wrong field count,
            not a number, NaN or infinite); the message names the file and the line (or entry).
    """
    p = Path(path)
    text = _read_text(p)
    segs = _parse_json(p, text) if p.name.lower().endswith(".json") else _parse_txt(p, text)
    segs = drop_degenerate(segs)
    if len(segs) == 0:
        raise MapError(p, "vector map holds only zero-length segments")
    segs.setflags(write=False)
    return segs
