"""Errors raised while loading or using maps (vector maps, navigation graphs, map folders).

Every :class:`MapError` message names the file it is about, the line when there is one, and what is
wrong, in the form ``<file>: line <n>: <what>`` (or ``<file>: <what>`` without a line).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any


class MapError(ValueError):
    """A map file (or a map name) is unusable.

    Attributes:
        path: the file (or map name / folder) the error is about, as given.
        line: 1-based line number in that file, or ``None`` when not applicable.
        what: the description of the problem, without the file/line prefix.
    """

    def __init__(self, path: str | Path | None, what: str, line: int | None = None) -> None:
        self.path = path
        self.line = line
        self.what = what
        where = str(path) if path is not None else "<unknown file>"
        if line is not None:
            where += f": line {line}"
        super().__init__(f"{where}: {what}")


class NoPathError(MapError):
    """The navigation graph holds no route between the requested start and goal.

    Raised by :meth:`agentd.world.navgraph.NavGraph.plan`; ``path`` is the graph's source file.
    """


def json_float(path: Path, value: Any, where: str, what: str = "value") -> float:
    """A finite number from a JSON map file (numbers may be strings, as SocialGym writes them);
    raises :class:`MapError` naming the file, ``where`` and what is wrong."""
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise MapError(path, f"{where}: expected a number, got {value!r}")
    try:
        v = float(value)
    except ValueError:
        raise MapError(path, f"{where}: not a number: {value!r}") from None
    if not math.isfinite(v):
        raise MapError(path, f"{where}: non-finite {what} {value!r}")
    return v
