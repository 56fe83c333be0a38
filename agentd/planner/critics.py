"""Named, weighted critics: the local planner's cost J(arc) = Σ_m w_m φ_m(arc).

Each critic is a small pure function of the rollouts and the carrot that returns one feature value
φ per arc (lower is better). The planner adds them up with the weights of the robot config's
``planner.weights`` section, in the style of Nav2's DWB critics. Register a new critic with
:func:`critic` and give it a weight in the config model (``agentd.core.config.CriticWeights``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from agentd.planner.arcs import Rollouts

CriticFn = Callable[[Rollouts, np.ndarray], np.ndarray]
#: A critic that also reads the path direction at the carrot (rad, body frame; None: unknown).
PathCriticFn = Callable[[Rollouts, np.ndarray, "float | None"], np.ndarray]

CRITICS: dict[str, CriticFn] = {}


def critic(name: str) -> Callable[[CriticFn], CriticFn]:
    """Register ``fn`` as the critic ``name``."""

    def register(fn: CriticFn) -> CriticFn:
        CRITICS[name] = fn
        return fn

    return register


@critic("progress")
def progress(r: Rollouts, target: np.ndarray) -> np.ndarray:
    """Distance (m) from the arc's (obstacle-cut) endpoint to the carrot: how far the arc leaves us."""
    return np.hypot(r.end[:, 0] - target[0], r.end[:, 1] - target[1])


@critic("free_path")
def free_path(r: Rollouts, target: np.ndarray) -> np.ndarray:
    """Minus the usable arc length (m): longer free arcs are better."""
    return -r.length


@critic("obstructed")
def obstructed(r: Rollouts, target: np.ndarray) -> np.ndarray:
    """How much of the arc an obstacle cuts off (m): cap − length. An arc that ends against a wall
    close to the carrot is a dead end, not progress (graph_navigation scores it as progress)."""
    return np.maximum(r.cap - r.length, 0.0)


@critic("clearance")
def clearance(r: Rollouts, target: np.ndarray) -> np.ndarray:
    """Minus the clearance (m) between the footprint and the nearest obstacle along the arc."""
    return -r.clearance


@critic("path_align")
def path_align(r: Rollouts, target: np.ndarray, path_heading: float | None = None) -> np.ndarray:
    """How far (rad) the heading at the arc's end is from the path's direction at the carrot: a
    robot that must pass a tight opening lines up with the path before it, rather than reaching the
    opening at the angle of a straight shot at the carrot. Zero when the path direction is unknown."""
    if path_heading is None:
        return np.zeros(r.curvature.size)
    d = r.end_heading - path_heading
    return np.abs(np.arctan2(np.sin(d), np.cos(d)))


PATH_CRITICS = {"path_align"}


@dataclass(frozen=True, slots=True)
class Scored:
    """The total cost per arc and each critic's weighted share, for inspection and tests."""

    total: np.ndarray
    parts: dict[str, np.ndarray]


def score(
    r: Rollouts, target: np.ndarray, weights: dict[str, float], path_heading: float | None = None
) -> Scored:
    """J = Σ w_m φ_m over the critics with a non-zero weight; blocked arcs (length 0) cost +inf.
    ``path_heading``: the path's direction at the carrot (rad, body frame), for ``path_align``."""
    total = np.zeros(r.curvature.size)
    parts: dict[str, np.ndarray] = {}
    for name, w in weights.items():
        if w == 0.0:
            continue
        try:
            fn = CRITICS[name]
        except KeyError:
            raise KeyError(f"unknown critic {name!r}; known: {', '.join(sorted(CRITICS))}") from None
        part = w * (fn(r, target, path_heading) if name in PATH_CRITICS else fn(r, target))
        parts[name] = part
        total = total + part
    total = np.where(r.length > 0.0, total, np.inf)
    return Scored(total, parts)
