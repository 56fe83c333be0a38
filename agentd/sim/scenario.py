"""Scenarios: ``<name>.scenario.yaml`` files (format: ``maps/README.md``) and sampling trials from them.

A scenario names a map (walls + navigation graph), its conflict zones, the gap used for the flow-rate
metric, the robot kinds that fit, defaults (kind, robot count, time limit, success radius), and where
robots start and go: either *groups* (flows from a start region to goal region(s), robots dealt to
the groups round-robin) or an explicit list of *robots*.

All coordinates are metres in the map frame, headings radians (counter-clockwise from +x), arc angles
degrees, times seconds.

* :func:`load_scenario` reads and validates a scenario (bundled name or path); every problem is a
  :class:`ScenarioError` naming the file and the key path (``<file>: <key.path>: <message>``).
* :func:`sample_trial` draws one trial's robots: starts and goals clear of the walls by the robot's
  circumscribed radius plus its obstacle margin, mutually separated by the sum of both robots' radii
  and margins plus :data:`SEPARATION_SLACK` (so footprints never overlap, whatever the headings), and
  reachable: the segment from each point to its projection onto the nearest navigation-graph edge
  crosses no wall (so the global planner's first and last legs stay in the same room); and parked
  robots stay out of the way: no robot's goal disc comes within half an envelope of another robot's
  global route (except that route's final stretch), see :func:`sample_trial`.
  Deterministic for a given seed.
* :func:`check_fit` refuses a robot kind whose envelope (width + 2·margin) is not narrower than the
  scenario's narrowest gap, or that the scenario does not list in ``kinds``.
* :func:`max_robots` says how many robots of a kind the sampler can place.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import networkx as nx
import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from agentd.core.config import ConfigError, RobotConfig, load_robot_config
from agentd.resources import bundled_map_dir
from agentd.world import ConflictZone, MapData, MapError, NavGraph, NoPathError, load_map

SCENARIO_SUFFIX = ".scenario.yaml"
#: Extra centre distance (m) between two robots beyond the sum of their radii and margins.
SEPARATION_SLACK = 0.1
#: Rect regions are sampled on a grid this fine (m), coarser for very large rects.
GRID_STEP = 0.05
#: Arc regions are sampled this finely along the arc (m).
ARC_STEP = 0.01
#: At most this many grid candidates per rect region.
MAX_RECT_CANDIDATES = 40_000
#: Random placement attempts before falling back to the deterministic greedy packing.
RANDOM_ATTEMPTS = 60
HEADING_RULES = ("zone", "gap", "goal")
#: A goal pick gives up on a start after this many prefilter hits that NavGraph.plan refuted.
MAX_ROUTE_CHECKS = 64
_CHUNK = 2048  # candidate points per vectorised batch (memory bound)
_GOAL_CHUNK = 1024  # goal candidates whose routes are checked per batch
_BUDGET = 1 << 18  # array elements per batch of point-to-route distances


class ScenarioError(ValueError):
    """A scenario that cannot be loaded or used; the message names the file and the key path."""


# ============================================================================================== schema
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ArcSpec(_Strict):
    """Points on a circular arc: ``center`` (m), ``radius`` (m), angles (deg, CCW from +x)."""

    center: tuple[float, float]
    radius: float = Field(gt=0, le=1000, description="m")
    from_deg: float = Field(ge=-720, le=720, description="deg, CCW from +x")
    to_deg: float = Field(ge=-720, le=720, description="deg, CCW from +x; ≥ from_deg")

    @model_validator(mode="after")
    def _check(self) -> ArcSpec:
        if self.to_deg < self.from_deg:
            raise ValueError("to_deg must be ≥ from_deg (the arc runs counter-clockwise)")
        if self.to_deg - self.from_deg > 360:
            raise ValueError("the arc spans more than 360°")
        return self


class RegionSpec(_Strict):
    """Where robots start or go: exactly one of ``rect``, ``arc`` or ``points`` (m, map frame)."""

    rect: list[float] | None = Field(None, description="[xmin, ymin, xmax, ymax] (m)")
    arc: ArcSpec | None = None
    points: list[list[float]] | None = Field(None, description="[x, y] or [x, y, θ] (m, m, rad)")

    @field_validator("rect")
    @classmethod
    def _rect(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and len(v) != 4:
            raise ValueError(f"expected [xmin, ymin, xmax, ymax], got {len(v)} numbers")
        return v

    @field_validator("points")
    @classmethod
    def _points(cls, v: list[list[float]] | None) -> list[list[float]] | None:
        if v is None:
            return v
        if not v:
            raise ValueError("needs at least one point")
        for i, p in enumerate(v):
            if len(p) not in (2, 3):
                raise ValueError(f"point {i}: expected [x, y] or [x, y, θ], got {len(p)} numbers")
        return v

    @model_validator(mode="after")
    def _one(self) -> RegionSpec:
        given = [k for k in ("rect", "arc", "points") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                f"give exactly one of 'rect', 'arc', 'points' (got {', '.join(given) or 'none'})"
            )
        if self.rect is not None:
            xmin, ymin, xmax, ymax = self.rect
            if xmin > xmax or ymin > ymax:
                raise ValueError("rect must be [xmin, ymin, xmax, ymax] with xmin ≤ xmax and ymin ≤ ymax")
        return self


class ZoneSpec(_Strict):
    """A conflict zone: a simple polygon (≥ 3 vertices, m, map frame), and what kind of place it is."""

    name: str = Field(min_length=1)
    polygon: list[tuple[float, float]] = Field(min_length=3)
    kind: Literal["passage", "junction"] = Field(
        "passage",
        description="passage: flows go through it one way or the other (a door, a corridor); "
        "junction: flows cross in it. The by-zone-kind speed policy treats them differently",
    )


class GapSpec(_Strict):
    """The bottleneck for ``flow_rate``: its width z (m) and the line robots cross (two points, m)."""

    width: float = Field(gt=0, le=100, description="z (m)")
    line: tuple[tuple[float, float], tuple[float, float]]

    @model_validator(mode="after")
    def _check(self) -> GapSpec:
        (x1, y1), (x2, y2) = self.line
        if math.hypot(x2 - x1, y2 - y1) <= 0:
            raise ValueError("the gap line's two points coincide")
        return self


class DefaultsSpec(_Strict):
    """What a run uses unless told otherwise."""

    kind: str | None = Field(None, description="robot kind (default: the first of 'kinds', else jackal)")
    robots: int = Field(4, ge=1, le=1000, description="robot count")
    time_limit: float = Field(75.0, gt=0, le=36_000, description="s")
    success_radius: float = Field(0.5, gt=0, le=100, description="m")


class GroupSpec(_Strict):
    """A flow of robots from a start region to goal region(s)."""

    name: str | None = None
    start: RegionSpec
    goal: list[RegionSpec] = Field(min_length=1, description="one region or a list of regions")
    goal_choice: Literal["own", "other-group"] = "own"
    heading: str | float | None = Field(
        None, description="'zone', 'gap', 'goal' or θ (rad); default: zone if any, else gap if any, else goal"
    )

    @field_validator("goal", mode="before")
    @classmethod
    def _wrap(cls, v: Any) -> Any:
        return [v] if isinstance(v, dict) else v

    @field_validator("heading", mode="before")
    @classmethod
    def _heading(cls, v: Any) -> Any:
        if v is None:
            return v
        if isinstance(v, str):
            if v in HEADING_RULES:
                return v
            raise ValueError(f"expected one of {', '.join(HEADING_RULES)} or an angle in rad, got {v!r}")
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(
                f"expected one of {', '.join(HEADING_RULES)} or a finite angle in rad, got {v!r}"
            )
        return float(v)


class RobotEntry(_Strict):
    """One explicitly placed robot."""

    kind: str | None = None
    start: tuple[float, float, float] = Field(description="x, y (m), θ (rad)")
    goal: tuple[float, float] = Field(description="x, y (m)")


class ScenarioSpec(_Strict):
    """The contents of a ``<name>.scenario.yaml`` file (see ``maps/README.md``)."""

    description: str = ""
    map: str | None = Field(None, description="bundled map name or path relative to the scenario file")
    zones: list[ZoneSpec] = Field(default_factory=list)
    gap: GapSpec | None = None
    narrowest_passage: float | None = Field(None, gt=0, le=100, description="m")
    kinds: list[str] | None = Field(None, min_length=1)
    defaults: DefaultsSpec = DefaultsSpec()
    goals_clear_of_starts: bool = False
    groups: list[GroupSpec] | None = Field(None, min_length=1)
    robots: list[RobotEntry] | None = Field(None, min_length=1)


def _format_validation_error(source: str, err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        elif e["type"] == "value_error" and "error" in e.get("ctx", {}):
            msg = str(e["ctx"]["error"])
        lines.append(f"{source}: {loc}: {msg}")
    return "\n".join(lines)


def _semantic_problems(spec: ScenarioSpec) -> list[tuple[str, str]]:
    """Cross-key checks pydantic cannot express field by field: ``(key path, message)`` pairs."""
    out: list[tuple[str, str]] = []
    if (spec.groups is None) == (spec.robots is None):
        out.append(("(top level)", "give either 'groups' or 'robots' (exactly one of them)"))
    seen: set[str] = set()
    for i, z in enumerate(spec.zones):
        if z.name in seen:
            out.append((f"zones.{i}.name", f"duplicate zone name {z.name!r}"))
        seen.add(z.name)
    if spec.kinds is not None and spec.defaults.kind is not None and spec.defaults.kind not in spec.kinds:
        out.append(("defaults.kind", f"{spec.defaults.kind!r} is not one of kinds: {', '.join(spec.kinds)}"))
    for i, g in enumerate(spec.groups or []):
        if g.heading == "zone" and not spec.zones:
            out.append((f"groups.{i}.heading", "'zone' needs at least one entry in 'zones'"))
        if g.heading == "gap" and spec.gap is None:
            out.append((f"groups.{i}.heading", "'gap' needs a 'gap'"))
        if g.goal_choice == "other-group" and len(spec.groups or []) < 2:
            out.append((f"groups.{i}.goal_choice", "'other-group' needs at least two groups"))
    return out


# ============================================================================================ scenario
@dataclass(frozen=True, eq=False)
class Scenario:
    """A loaded, validated scenario.

    Attributes:
        name: scenario name (the file name without ``.scenario.yaml``).
        path: the scenario file.
        spec: the validated file contents.
        vectormap_path: the map's ``.vectormap.txt`` (its ``.navigation.json`` lies beside it).
        zones: conflict zones (polygons in m, map frame), ``kind`` as the file says (``"passage"``
            unless told ``"junction"``).
        gap_line: ``(2, 2)`` endpoints (m) of the gap line, or ``None``.
        gap_width: gap width z (m), or ``None``.
    """

    name: str
    path: Path
    spec: ScenarioSpec
    vectormap_path: Path
    zones: tuple[ConflictZone, ...]
    gap_line: np.ndarray | None
    gap_width: float | None
    _cache: dict[Any, Any] = field(default_factory=dict, repr=False)

    @property
    def map_name(self) -> str:
        return self.vectormap_path.name.removesuffix(".vectormap.txt").removesuffix(".vectormap.json")

    @property
    def kinds(self) -> tuple[str, ...] | None:
        """Robot kinds allowed here, or ``None`` for any kind that fits the narrowest passage."""
        return tuple(self.spec.kinds) if self.spec.kinds is not None else None

    @property
    def default_kind(self) -> str:
        if self.spec.defaults.kind is not None:
            return self.spec.defaults.kind
        return self.spec.kinds[0] if self.spec.kinds else "jackal"

    @property
    def default_robots(self) -> int:
        return self.spec.defaults.robots

    @property
    def time_limit(self) -> float:
        """Episode time limit (s)."""
        return self.spec.defaults.time_limit

    @property
    def success_radius(self) -> float:
        """A robot has arrived within this distance (m) of its goal."""
        return self.spec.defaults.success_radius

    @property
    def narrowest_passage(self) -> float | None:
        """The width (m) a robot's envelope must stay below: ``narrowest_passage``, else ``gap.width``."""
        if self.spec.narrowest_passage is not None:
            return self.spec.narrowest_passage
        return self.gap_width

    @property
    def gap_line_tuple(self) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """The gap line as plain tuples (m), as the simulator takes it."""
        if self.gap_line is None:
            return None
        (x1, y1), (x2, y2) = self.gap_line.tolist()
        return ((x1, y1), (x2, y2))

    def map_data(self) -> MapData:
        """The map (walls + navigation graph), loaded once."""
        if "map" not in self._cache:
            try:
                self._cache["map"] = load_map(self.vectormap_path)
            except MapError as exc:
                raise ScenarioError(f"{self.path}: map: {exc}") from exc
        return self._cache["map"]

    @property
    def walls(self) -> np.ndarray:
        """``(M, 4)`` wall segments (m, map frame)."""
        return self.map_data().walls


def list_bundled_scenarios() -> list[str]:
    """Sorted names of the bundled scenarios (folders ``<name>/`` holding ``<name>.scenario.yaml``)."""
    root = bundled_map_dir()
    if not root.is_dir():
        return []
    return sorted(d.name for d in root.iterdir() if (d / f"{d.name}{SCENARIO_SUFFIX}").is_file())


def _find_vectormap(folder: Path, stem: str) -> Path | None:
    for suffix in (".vectormap.txt", ".vectormap.json"):
        if (folder / f"{stem}{suffix}").is_file():
            return folder / f"{stem}{suffix}"
    return None


def _resolve_map(value: str | None, scenario_path: Path) -> Path:
    """The ``.vectormap.txt`` the ``map`` key refers to (see maps/README.md)."""
    here = scenario_path.parent
    if value is None:
        stem = scenario_path.name.removesuffix(SCENARIO_SUFFIX)
        vm = _find_vectormap(here, stem)
        if vm is None:
            raise ScenarioError(
                f"{scenario_path}: map: no 'map' key, and no {stem}.vectormap.txt beside the scenario file"
            )
        return vm
    text = value.strip()
    plain = bool(text) and "/" not in text and "\\" not in text and not text.startswith(".")
    if plain:
        vm = _find_vectormap(bundled_map_dir() / text, text)
        if vm is not None:
            return vm
    p = Path(text).expanduser()
    if not p.is_absolute():
        p = here / p
    if p.is_dir():
        vm = _find_vectormap(p, p.resolve().name)
        if vm is not None:
            return vm
        raise ScenarioError(f"{scenario_path}: map: folder {p} has no {p.resolve().name}.vectormap.txt")
    if p.is_file():
        for suffix in (".vectormap.txt", ".vectormap.json", ".navigation.json", ".navigation.txt"):
            if p.name.endswith(suffix):
                stem = p.name.removesuffix(suffix)
                vm = _find_vectormap(p.parent, stem)
                if vm is not None:
                    return vm
                raise ScenarioError(f"{scenario_path}: map: no {stem}.vectormap.txt beside {p}")
        raise ScenarioError(f"{scenario_path}: map: {p} is not a .vectormap.txt or .navigation.json file")
    bundled = ", ".join(sorted(d.parent.name for d in bundled_map_dir().glob("*/*.vectormap.txt")))
    raise ScenarioError(
        f"{scenario_path}: map: {value!r} is neither a bundled map ({bundled}) nor a path "
        f"(relative to {here})"
    )


def _resolve_scenario_path(name_or_path: str | Path) -> Path:
    if isinstance(name_or_path, Path):
        p = name_or_path
    else:
        text = name_or_path.strip()
        plain = bool(text) and "/" not in text and "\\" not in text and not text.endswith((".yaml", ".yml"))
        if plain:
            bundled = bundled_map_dir() / text / f"{text}{SCENARIO_SUFFIX}"
            if bundled.is_file():
                return bundled
            if not Path(text).exists():
                names = ", ".join(list_bundled_scenarios()) or "(none)"
                raise ScenarioError(
                    f"unknown scenario {text!r}; bundled scenarios: {names} (or give a path to a "
                    f"{SCENARIO_SUFFIX} file)"
                )
        p = Path(text).expanduser()
    if p.is_dir():
        inside = p / f"{p.resolve().name}{SCENARIO_SUFFIX}"
        if inside.is_file():
            return inside
        raise ScenarioError(f"{p}: folder holds no {p.resolve().name}{SCENARIO_SUFFIX}")
    if not p.is_file():
        names = ", ".join(list_bundled_scenarios()) or "(none)"
        raise ScenarioError(f"{p}: no such scenario file; bundled scenarios: {names}")
    return p


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario: a bundled name (``doorway``), a ``.scenario.yaml`` path, or a
    folder holding ``<folder name>.scenario.yaml``.

    Raises:
        ScenarioError: unknown name (lists the bundled scenarios), unreadable or invalid YAML, unknown
            keys or bad values (``<file>: <key.path>: <message>``), an unresolvable ``map``.
    """
    path = _resolve_scenario_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read: {exc}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: (top level): expected a mapping of keys, got {type(data).__name__}")
    try:
        spec = ScenarioSpec.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_format_validation_error(str(path), exc)) from None
    problems = _semantic_problems(spec)
    if problems:
        raise ScenarioError("\n".join(f"{path}: {loc}: {msg}" for loc, msg in problems))
    vm = _resolve_map(spec.map, path)
    try:
        zones = tuple(
            ConflictZone(z.name, np.asarray(z.polygon, dtype=float), z.kind) for z in spec.zones
        )
    except ValueError as exc:
        raise ScenarioError(f"{path}: zones: {exc}") from None
    gap_line = None if spec.gap is None else np.asarray(spec.gap.line, dtype=float)
    if gap_line is not None:
        gap_line.setflags(write=False)
    return Scenario(
        name=path.name.removesuffix(SCENARIO_SUFFIX).removesuffix(".yaml").removesuffix(".yml"),
        path=path,
        spec=spec,
        vectormap_path=vm,
        zones=zones,
        gap_line=gap_line,
        gap_width=None if spec.gap is None else spec.gap.width,
    )


# ============================================================================================ fitting
def _robot_config(kind: str | RobotConfig) -> RobotConfig:
    if isinstance(kind, RobotConfig):
        return kind
    try:
        return load_robot_config(kind)
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None


def check_fit(scenario: Scenario, robot_config: RobotConfig) -> None:
    """Refuse a robot kind that cannot run this scenario.

    Raises:
        ScenarioError: the envelope width (footprint width + 2·obstacle margin, m) is not below the
            narrowest passage (``narrowest_passage``, else ``gap.width``), or the kind is not listed in
            the scenario's ``kinds``. The message names the gap and the footprint.
    """
    cfg = robot_config
    fp = cfg.footprint
    margin = cfg.planner.obstacle_margin
    need = cfg.envelope_width()
    passage = scenario.narrowest_passage
    if passage is not None and need >= passage:
        what = "narrowest passage" if scenario.spec.narrowest_passage is not None else "gap"
        raise ScenarioError(
            f"{scenario.name} ({scenario.path}): robot kind {cfg.kind!r} does not fit: its footprint "
            f"{fp.length:g} × {fp.width:g} m with a {margin:g} m margin on each side needs {need:g} m, but "
            f"the {what} is {passage:g} m wide"
        )
    if scenario.kinds is not None and cfg.kind not in scenario.kinds:
        raise ScenarioError(
            f"{scenario.name} ({scenario.path}): robot kind {cfg.kind!r} is not one of the kinds this "
            f"scenario allows: {', '.join(scenario.kinds)} (footprint {fp.length:g} × {fp.width:g} m, "
            f"margin {margin:g} m)"
        )


# =========================================================================================== geometry
def _point_segment_min_distance(pts: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """``(K,)`` distance (m) from each point to the nearest of the segments ``(M, 4)``."""
    out = np.empty(len(pts))
    a = segs[:, 0:2]
    d = segs[:, 2:4] - a
    len2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
    for s in range(0, len(pts), _CHUNK):
        p = pts[s : s + _CHUNK, None, :]
        t = np.clip(np.einsum("kmi,mi->km", p - a, d) / len2, 0.0, 1.0)
        q = a + t[..., None] * d
        out[s : s + _CHUNK] = np.sqrt(np.min(np.sum((p - q) ** 2, axis=-1), axis=1))
    return out


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z of (a − o) × (b − o), broadcast over leading axes."""
    ax, ay = a[..., 0] - o[..., 0], a[..., 1] - o[..., 1]
    bx, by = b[..., 0] - o[..., 0], b[..., 1] - o[..., 1]
    return ax * by - ay * bx


def segments_cross_walls(p: np.ndarray, q: np.ndarray, walls: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """``(K,)`` whether the segment ``p[k] → q[k]`` (m) crosses or touches any wall segment ``(M, 4)``.

    Zero-length segments never cross; a wall endpoint lying on the segment counts as a touch.
    """
    out = np.zeros(len(p), dtype=bool)
    wa, wb = walls[None, :, 0:2], walls[None, :, 2:4]
    for s in range(0, len(p), _CHUNK):
        a, b = p[s : s + _CHUNK, None, :], q[s : s + _CHUNK, None, :]
        d1, d2 = _cross(wa, wb, a), _cross(wa, wb, b)
        d3, d4 = _cross(a, b, wa), _cross(a, b, wb)
        proper = (d1 * d2 < 0) & (d3 * d4 < 0)
        seg = b - a
        len2 = np.einsum("kmi,kmi->km", seg, seg)
        touch = np.zeros_like(proper)
        for w in (wa, wb):
            t = np.clip(np.einsum("kmi,kmi->km", w - a, seg) / np.maximum(len2, 1e-18), 0.0, 1.0)
            close = np.sum((a + t[..., None] * seg - w) ** 2, axis=-1) <= tol * tol
            touch |= close & (len2 > tol * tol)
        out[s : s + _CHUNK] = np.any((proper & (len2 > tol * tol)) | touch, axis=1)
    return out


def free_mask(scenario: Scenario, xy: np.ndarray, clearance: float) -> np.ndarray:
    """``(K,)`` whether each point (m) is usable as a start or goal: at least ``clearance`` (m) from every
    wall, and the segment to its projection on the nearest navigation-graph edge crosses no wall."""
    md = scenario.map_data()
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    ok = _point_segment_min_distance(pts, md.walls) >= clearance
    idx = np.flatnonzero(ok)
    for s in range(0, len(idx), _CHUNK):
        sel = idx[s : s + _CHUNK]
        _, proj, _ = md.graph.project_many(pts[sel])
        ok[sel] &= ~segments_cross_walls(pts[sel], proj, md.walls)
    return ok


@dataclass(frozen=True)
class _Body:
    kind: str
    radius: float  # m, circumscribed radius of the footprint about the base link
    margin: float  # m, planner obstacle margin
    half_envelope: float  # m, half the envelope width: footprint width / 2 + margin

    @property
    def clearance(self) -> float:
        """Radius (m) of the disc a robot of this kind occupies, margin included."""
        return self.radius + self.margin

    @property
    def separation(self) -> float:
        """Centre distance (m) two robots of this kind keep."""
        return 2 * (self.radius + self.margin) + SEPARATION_SLACK

    @property
    def route_gap(self) -> float:
        """Distance (m) a parked robot's centre keeps from another robot's route (half the envelope of the
        robot driving by + the parked robot's disc), and the length of a route's final stretch that rule
        exempts (so neighbouring goals stay allowed)."""
        return self.half_envelope + self.clearance


def _body(cfg: RobotConfig) -> _Body:
    return _Body(cfg.kind, cfg.footprint_obj().radius, cfg.planner.obstacle_margin, cfg.envelope_width() / 2)


@dataclass(frozen=True)
class _Cands:
    """Candidate points of one region: ``xy`` (K, 2) m, ``theta`` (K,) rad (NaN: use the heading rule),
    ``ok`` (K,) free for the body in question, where :meth:`NavGraph.plan` projects each point (``edge``
    (K,) edge row, −1 if the graph has no usable edge; ``proj`` (K, 2) m), and ``order`` (K,) the
    greedy packing's order of the points (see :func:`_greedy_order`)."""

    xy: np.ndarray
    theta: np.ndarray
    ok: np.ndarray
    edge: np.ndarray
    proj: np.ndarray
    order: np.ndarray


def _region_points(region: RegionSpec) -> tuple[np.ndarray, np.ndarray]:
    if region.rect is not None:
        xmin, ymin, xmax, ymax = region.rect
        step = max(GRID_STEP, math.sqrt((xmax - xmin) * (ymax - ymin) / MAX_RECT_CANDIDATES))
        xs = np.linspace(xmin, xmax, max(1, round((xmax - xmin) / step) + 1))
        ys = np.linspace(ymin, ymax, max(1, round((ymax - ymin) / step) + 1))
        gx, gy = np.meshgrid(xs, ys)  # row-major: y outer, x inner (ties in _greedy_order keep it)
        xy = np.round(np.column_stack([gx.ravel(), gy.ravel()]), 6)
        return xy, np.full(len(xy), np.nan)
    if region.arc is not None:
        arc = region.arc
        span = math.radians(arc.to_deg - arc.from_deg)
        n = max(1, math.ceil(arc.radius * span / ARC_STEP) + 1)
        ang = np.radians(np.linspace(arc.from_deg, arc.to_deg, n))
        cx, cy = arc.center
        xy = np.column_stack([cx + arc.radius * np.cos(ang), cy + arc.radius * np.sin(ang)])
        return xy, np.full(len(xy), np.nan)
    assert region.points is not None
    xy = np.array([p[:2] for p in region.points], dtype=float)
    theta = np.array([p[2] if len(p) == 3 else np.nan for p in region.points], dtype=float)
    return xy, theta


def _greedy_order(scenario: Scenario, xy: np.ndarray, start: bool) -> np.ndarray:
    """The order in which the greedy packing tries a region's points: starts nearest the passage first
    (their routes leave the room before passing anyone's goal), goals farthest from it first (robots
    park from the back forwards, clear of the later robots' way). The passage is the nearest conflict
    zone's centroid, else the gap line's midpoint; with neither the region's own order (row-major
    for a rect: y outer, x inner). Ties keep the region's order."""
    if scenario.zones:
        cents = np.array([z.centroid for z in scenario.zones])
    elif scenario.gap_line is not None:
        cents = scenario.gap_line.mean(axis=0)[None]
    else:
        return np.arange(len(xy))
    d = np.min(np.hypot(xy[:, None, 0] - cents[None, :, 0], xy[:, None, 1] - cents[None, :, 1]), axis=1)
    d = np.round(d, 9)
    return np.argsort(d if start else -d, kind="stable")


def _candidates(scenario: Scenario, key: tuple[Any, ...], region: RegionSpec, body: _Body) -> _Cands:
    ck = ("cands", *key, round(body.clearance, 9))
    if ck not in scenario._cache:
        xy, theta = _region_points(region)
        xy.setflags(write=False)
        edge, proj = _graph_projection(scenario.map_data().graph, xy)
        ok = free_mask(scenario, xy, body.clearance)
        order = _greedy_order(scenario, xy, key[0] == "start")
        scenario._cache[ck] = _Cands(xy, theta, ok, edge, proj, order)
    return scenario._cache[ck]


# ============================================================================================= routes
def _graph_projection(graph: NavGraph, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where :meth:`NavGraph.plan` projects each point ``(K, 2)`` (m): ``(edge row (K,), point (K, 2))``,
    the nearest edge it may use (no stairs when there are any), lowest row on ties; edge −1 (and the
    point itself) when no edge is usable. Same arithmetic as the planner's, so the same edge."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    edge = np.full(len(pts), -1, dtype=np.int64)
    proj = pts.copy()
    usable = np.flatnonzero(~graph.edge_has_stairs)
    if not len(usable):
        return edge, proj
    a = graph.nodes[graph.edges[usable, 0]]
    d = graph.nodes[graph.edges[usable, 1]] - a
    len2 = np.einsum("ij,ij->i", d, d)
    for s in range(0, len(pts), _CHUNK):
        p = pts[s : s + _CHUNK, None, :]
        rel = p - a[None]
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(len2 > 0, (rel[..., 0] * d[:, 0] + rel[..., 1] * d[:, 1]) / len2, 0.0)
        t = np.clip(t, 0.0, 1.0)
        q = a[None] + t[..., None] * d[None]
        diff = q - p
        i = np.argmin(np.einsum("kei,kei->ke", diff, diff), axis=1)
        rows = np.arange(len(i))
        edge[s : s + _CHUNK] = usable[i]
        proj[s : s + _CHUNK] = q[rows, i]
    return edge, proj


def _route_distance(q: np.ndarray, polys: np.ndarray, cut: float) -> np.ndarray:
    """``(C, Q)`` distance (m) from each point of ``q`` ``(Q, 2)`` to each polyline of ``polys``
    ``(C, K, 2)`` without its final ``cut`` metres (measured along the polyline); ``inf`` where nothing
    is left of it."""
    q = np.asarray(q, dtype=float).reshape(-1, 2)
    polys = np.asarray(polys, dtype=float)
    out = np.full((len(polys), len(q)), np.inf)
    if polys.shape[1] < 2 or not len(q):
        return out
    step = max(1, _BUDGET // (len(q) * (polys.shape[1] - 1)))
    for s in range(0, len(polys), step):
        a = polys[s : s + step, :-1, :]  # (C, S, 2) segment starts
        d = polys[s : s + step, 1:, :] - a
        seg = np.hypot(d[..., 0], d[..., 1])
        rem = np.cumsum(seg[:, ::-1], axis=1)[:, ::-1]  # length from each segment's start to the end
        with np.errstate(invalid="ignore", divide="ignore"):
            tmax = np.where(seg > 0, np.clip((rem - cut) / seg, 0.0, 1.0), 1.0)  # kept part: t ≤ tmax
        rel = q[None, None, :, :] - a[:, :, None, :]  # (C, S, Q, 2)
        dot = rel[..., 0] * d[..., None, 0] + rel[..., 1] * d[..., None, 1]
        t = np.clip(dot / np.maximum(seg * seg, 1e-18)[..., None], 0.0, tmax[..., None])
        ex = rel[..., 0] - t * d[..., None, 0]
        ey = rel[..., 1] - t * d[..., None, 1]
        dist = np.where((rem >= cut)[..., None], np.hypot(ex, ey), np.inf)
        out[s : s + step] = dist.min(axis=1)
    return out


@dataclass(frozen=True)
class _Fan:
    """Shortest routes from one start over the graph: :meth:`NavGraph.plan` from the start to a goal
    projecting onto edge (u, v) at p is ``prefix[w] + [p, goal]`` with w the cheaper of u, v by
    ``cost[w] + |w − p|`` (row N: the goal's edge is the start's own, the route runs along it)."""

    xy: np.ndarray  # (2,) the start (m)
    edge: int  # the start's edge row
    prefix: np.ndarray  # (N + 1, M, 2): start, its projection, the nodes up to node w; front-padded
    cost: np.ndarray  # (N,) route length (m) from the start to each node, inf if unreachable


class _Router:
    """Global routes for the placement rule: :meth:`NavGraph.plan` (the truth; every chosen goal is
    checked with it) and a vectorised stand-in from one start to many goals (a prefilter: A*'s ties may
    break differently, which costs a plan call, never a wrong layout)."""

    def __init__(self, graph: NavGraph) -> None:
        self.graph = graph
        self.nodes = graph.nodes
        self.edges = graph.edges
        g = nx.Graph()
        g.add_nodes_from(range(graph.num_nodes))
        lengths = graph.edge_lengths
        for i in np.flatnonzero(~graph.edge_has_stairs).tolist():
            u, v = (int(x) for x in graph.edges[i])
            g.add_edge(u, v, weight=float(lengths[i]))
        self._g = g

    def plan(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """The global plan (K, 2), or ``None`` when there is no route."""
        try:
            return self.graph.plan(start, goal)
        except NoPathError:
            return None

    def fan(self, start: np.ndarray) -> _Fan | None:
        """Routes from ``start`` (m) to every node; ``None`` when the graph has no usable edge."""
        e, p = _graph_projection(self.graph, start)
        es = int(e[0])
        if es < 0:
            return None
        ps = p[0]
        g = nx.Graph(self._g)
        u, v = (int(x) for x in self.edges[es])
        g.remove_edge(u, v)
        g.add_edge("s", u, weight=float(np.hypot(*(ps - self.nodes[u]))))
        g.add_edge("s", v, weight=float(np.hypot(*(ps - self.nodes[v]))))
        dist, paths = nx.single_source_dijkstra(g, "s", weight="weight")
        n = len(self.nodes)
        cost = np.full(n, np.inf)
        rows: list[list[np.ndarray]] = []
        for w in range(n):
            if w in paths:
                cost[w] = dist[w]
                rows.append([start, ps, *(self.nodes[k] for k in paths[w][1:])])
            else:
                rows.append([start, ps])
        rows.append([start, ps])
        m = max(len(r) for r in rows)
        prefix = np.array([[start] * (m - len(r)) + r for r in rows], dtype=float)
        return _Fan(np.asarray(start, dtype=float), es, prefix, cost)

    def routes(self, fan: _Fan, cands: _Cands, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Stand-in for ``plan(fan.xy, cands.xy[idx])``: ``(C, M + 2, 2)`` polylines and ``(C,)`` whether
        a route exists."""
        e = cands.edge[idx]
        pg, gxy = cands.proj[idx], cands.xy[idx]
        ends = self.edges[np.maximum(e, 0)]
        cost = np.stack(
            [fan.cost[ends[:, k]] + np.hypot(*(self.nodes[ends[:, k]] - pg).T) for k in (0, 1)], axis=1
        )
        row = np.where(cost[:, 0] <= cost[:, 1], ends[:, 0], ends[:, 1])
        direct = e == fan.edge
        row = np.where(direct, len(self.nodes), row)
        reach = (e >= 0) & (direct | np.isfinite(cost.min(axis=1)))
        polys = np.concatenate([fan.prefix[row], pg[:, None, :], gxy[:, None, :]], axis=1)
        return polys, reach

    def pick_goal(
        self,
        fan: _Fan | None,
        start: np.ndarray,
        cands: _Cands,
        mask: np.ndarray,
        parked: np.ndarray,
        gap: float,
        rng: np.random.Generator | None,
    ) -> tuple[int, np.ndarray] | None:
        """A goal among ``cands`` where ``mask`` holds whose route from ``start`` keeps ``gap`` (m) from
        every ``parked`` goal ``(Q, 2)`` except on its final ``gap`` metres: the first such candidate
        (``rng=None``) or a uniformly random one. Returns ``(candidate index, route)`` or ``None`` (also
        after :data:`MAX_ROUTE_CHECKS` plan calls that the prefilter passed but plan refuted)."""
        if rng is None:
            free = cands.order[mask[cands.order]]
        else:
            free = np.flatnonzero(mask)
            free = free[rng.permutation(len(free))]
        checks = 0
        for s in range(0, len(free), _GOAL_CHUNK):
            idx = free[s : s + _GOAL_CHUNK]
            if fan is None:
                ok = np.ones(len(idx), dtype=bool)
            else:
                polys, ok = self.routes(fan, cands, idx)
                if len(parked):
                    ok &= _route_distance(parked, polys, gap).min(axis=1) >= gap
            for k in idx[ok].tolist():
                route = self.plan(start, cands.xy[k])
                if route is not None and (
                    not len(parked) or _route_distance(parked, route[None], gap).min() >= gap
                ):
                    return k, route
                checks += 1
                if checks >= MAX_ROUTE_CHECKS:
                    return None
        return None


# =========================================================================================== sampling
@dataclass(frozen=True)
class TrialRobot:
    """One robot of a trial: id ``r<i>``, kind, start pose (x m, y m, θ rad) and goal (x m, y m), both in
    the map frame."""

    robot_id: str
    kind: str
    start: tuple[float, float, float]
    goal: tuple[float, float]


@dataclass
class _Layout:
    starts: list[int] = field(default_factory=list)  # candidate index in the robot's start set
    goals: list[tuple[int, int, int]] = field(default_factory=list)  # (group, region, candidate index)

    def __len__(self) -> int:
        return len(self.starts)

    def head(self, n: int) -> _Layout:
        return _Layout(self.starts[:n], self.goals[:n])


@dataclass(frozen=True)
class _Problem:
    """What :func:`_place` places: the groups' start and goal candidates for one body, on one graph."""

    starts: list[_Cands]
    goals: list[list[_Cands]]
    other_group: list[bool]
    body: _Body
    goals_clear_of_starts: bool
    router: _Router


def _far(xy: np.ndarray, p: np.ndarray, sep: float) -> np.ndarray:
    d = xy - p
    return np.einsum("ij,ij->i", d, d) >= sep * sep - 1e-12


def _place(n: int, prob: _Problem, rng: np.random.Generator | None) -> _Layout:
    """Place up to ``n`` robots dealt round-robin to the groups; random (``rng``) or greedy (``rng=None``:
    always the first free candidate in :func:`_greedy_order`, groups tried cyclically). Returns the
    robots placed: all ``n``, or fewer when robot ``len(layout)`` could not be placed. The greedy run's
    robot i depends only on robots < i, so the length of a short greedy layout is the largest count it
    can place.

    A robot's goal must keep :attr:`_Body.route_gap` from the routes (:meth:`NavGraph.plan`, start to
    goal, without their final ``route_gap`` metres) of the robots before it, and its own route that far
    from their goals: goal candidates near a placed route are masked out, and each goal is picked among
    those whose route passes clear of the goals already placed."""
    ng = len(prob.starts)
    sep, gap, gcs = prob.body.separation, prob.body.route_gap, prob.goals_clear_of_starts
    s_mask = [c.ok.copy() for c in prob.starts]
    g_mask = [[c.ok.copy() for c in regs] for regs in prob.goals]
    parked: list[np.ndarray] = []
    lay = _Layout()

    def pick(c: _Cands, mask: np.ndarray) -> int:
        if rng is None:
            return int(c.order[np.argmax(mask[c.order])])
        free = np.flatnonzero(mask)
        return int(free[rng.integers(len(free))])

    for i in range(n):
        g = i % ng
        if not s_mask[g].any():
            return lay
        si = pick(prob.starts[g], s_mask[g])
        sp = prob.starts[g].xy[si]
        fan = prob.router.fan(sp)
        if prob.other_group[g]:
            if rng is None:
                order = [(g + k) % ng for k in range(1, ng)]
            else:
                order = [h for h in rng.permutation(ng).tolist() if h != g]
        else:
            order = [g]
        goals_xy = np.array(parked).reshape(-1, 2)
        choice, route = None, None
        for h in order:
            regions = list(range(len(prob.goals[h])))
            if rng is not None:
                regions = rng.permutation(regions).tolist()
            for r in regions:
                if not g_mask[h][r].any():
                    continue
                got = prob.router.pick_goal(fan, sp, prob.goals[h][r], g_mask[h][r], goals_xy, gap, rng)
                if got is not None:
                    choice, route = (h, r, got[0]), got[1]
                    break
            if choice is not None:
                break
        if choice is None or route is None:
            return lay
        gp = prob.goals[choice[0]][choice[1]].xy[choice[2]]
        for k in range(ng):
            s_mask[k] &= _far(prob.starts[k].xy, sp, sep)
            if gcs:
                s_mask[k] &= _far(prob.starts[k].xy, gp, sep)
            for r, c in enumerate(prob.goals[k]):
                m = g_mask[k][r]
                m &= _far(c.xy, gp, sep)
                if gcs:
                    m &= _far(c.xy, sp, sep)
                idx = np.flatnonzero(m)
                if len(idx):
                    m[idx[_route_distance(c.xy[idx], route[None], gap)[0] < gap]] = False
        parked.append(gp)
        lay.starts.append(si)
        lay.goals.append(choice)
    return lay


def _wrap(a: float) -> float:
    """Angle (rad) in [−π, π]; values already there (within 1e-6, e.g. a rounded π) are kept as given."""
    return a if abs(a) <= math.pi + 1e-6 else math.atan2(math.sin(a), math.cos(a))


def _heading(scenario: Scenario, rule: str | float | None, start: np.ndarray, goal: np.ndarray) -> float:
    """Start heading (rad) by the group's rule; ``None``: the zone if any, else the gap, else the goal."""
    if rule is None:
        rule = "zone" if scenario.zones else "gap" if scenario.gap_line is not None else "goal"
    if isinstance(rule, float):
        return _wrap(rule)
    if rule == "goal":
        target = goal
    elif rule == "gap":
        assert scenario.gap_line is not None
        target = scenario.gap_line.mean(axis=0)
    else:
        cents = np.array([z.centroid for z in scenario.zones])
        target = cents[int(np.argmin(np.hypot(*(cents - start).T)))]
    d = target - start
    return 0.0 if math.hypot(d[0], d[1]) < 1e-9 else math.atan2(d[1], d[0])


def _problem(scenario: Scenario, body: _Body) -> _Problem:
    groups = scenario.spec.groups or []
    starts = [_candidates(scenario, ("start", i), g.start, body) for i, g in enumerate(groups)]
    goals = [
        [_candidates(scenario, ("goal", i, r), reg, body) for r, reg in enumerate(g.goal)]
        for i, g in enumerate(groups)
    ]
    if "router" not in scenario._cache:
        scenario._cache["router"] = _Router(scenario.map_data().graph)
    return _Problem(
        starts,
        goals,
        [g.goal_choice == "other-group" for g in groups],
        body,
        scenario.spec.goals_clear_of_starts,
        scenario._cache["router"],
    )


def _greedy(scenario: Scenario, prob: _Problem, n: int) -> _Layout:
    """The greedy layout of ``n`` robots (shorter when fewer fit), from a per-body cache: the greedy
    layout of n robots is the first n of any longer one."""
    key = ("greedy", prob.body)
    cached: tuple[_Layout, bool] | None = scenario._cache.get(key)
    if cached is not None:
        lay, short = cached
        if len(lay) >= n or short:
            return lay.head(n)
    lay = _place(n, prob, None)
    scenario._cache[key] = (lay, len(lay) < n)
    return lay


def max_robots(scenario: Scenario, kind: str | RobotConfig | None = None, limit: int = 1000) -> int:
    """How many robots of ``kind`` (default: the scenario's) :func:`sample_trial` can place (≤ ``limit``).

    For groups this is the count the deterministic greedy packing reaches (sample_trial succeeds exactly
    up to it); for an explicit ``robots`` list, the list's length. Does not check :func:`check_fit`.
    """
    if scenario.spec.robots is not None:
        return min(len(scenario.spec.robots), limit)
    body = _body(_robot_config(kind if kind is not None else scenario.default_kind))
    return len(_greedy(scenario, _problem(scenario, body), limit))


def _rng(seed_or_rng: int | np.random.Generator | np.random.SeedSequence | None) -> np.random.Generator:
    if isinstance(seed_or_rng, np.random.Generator):
        return seed_or_rng
    return np.random.default_rng(seed_or_rng)


def sample_trial(
    scenario: Scenario,
    n_robots: int | None = None,
    kind: str | RobotConfig | None = None,
    seed_or_rng: int | np.random.Generator | np.random.SeedSequence | None = 0,
) -> list[TrialRobot]:
    """Draw the robots of one trial.

    Args:
        scenario: a loaded scenario.
        n_robots: robot count (default: ``defaults.robots``); robot ids are ``r0 .. r{N-1}``.
        kind: robot kind name or config for every robot (default: ``defaults.kind``); in an explicit
            ``robots`` list a robot's own ``kind`` wins.
        seed_or_rng: a seed (the same seed gives the same trial) or a ``numpy.random.Generator``.

    Groups: robot i belongs to group ``i mod G``; its start is drawn from the group's start region and
    its goal from the group's goal region(s) (``goal_choice: other-group``: from a random other group's
    goal regions). Starts and goals are on free candidates (see :func:`free_mask`), starts mutually
    separated, goals mutually separated (and clear of other robots' starts with
    ``goals_clear_of_starts``). Parked robots stay out of the others' way: no robot's goal disc (its
    circumscribed radius + margin) comes closer than half the envelope width (width / 2 + margin) to
    another robot's global route (:meth:`NavGraph.plan` from its start to its goal) except on that
    route's final (disc radius + half envelope) metres. Random placement is retried; if it keeps
    failing the greedy packing is used, so every count up to :func:`max_robots` succeeds.

    An explicit ``robots`` list is used as given: the route rule is not checked for it.

    Raises:
        ScenarioError: the kind does not fit (:func:`check_fit`), more robots than fit (the message says
            the maximum), more robots than an explicit list holds, or an explicit robot that is not
            clear of the walls or of another robot.
    """
    n = scenario.default_robots if n_robots is None else int(n_robots)
    if n < 1:
        raise ScenarioError(f"{scenario.name}: n_robots must be ≥ 1, got {n}")
    rng = _rng(seed_or_rng)
    if scenario.spec.robots is not None:
        return _explicit(scenario, n, kind)
    cfg = _robot_config(kind if kind is not None else scenario.default_kind)
    check_fit(scenario, cfg)
    body = _body(cfg)
    prob = _problem(scenario, body)
    lay = _greedy(scenario, prob, n)
    if len(lay) < n:
        raise ScenarioError(
            f"{scenario.name}: cannot place {n} {cfg.kind} robots: at most {len(lay)} fit (starts and "
            f"goals {body.separation:.3g} m apart and {body.clearance:.3g} m clear of the walls, and no "
            f"parked robot within {body.route_gap:.3g} m of another robot's route)"
        )
    for _ in range(RANDOM_ATTEMPTS):
        res = _place(n, prob, rng)
        if len(res) == n:
            lay = res
            break
    groups = scenario.spec.groups or []
    out = []
    for i in range(n):
        g = i % len(groups)
        sset = prob.starts[g]
        sxy = sset.xy[lay.starts[i]]
        h, r, k = lay.goals[i]
        gxy = prob.goals[h][r].xy[k]
        theta = float(sset.theta[lay.starts[i]])
        if not math.isfinite(theta):
            theta = _heading(scenario, groups[g].heading, sxy, gxy)
        out.append(
            TrialRobot(
                f"r{i}",
                cfg.kind,
                (float(sxy[0]), float(sxy[1]), _wrap(theta)),
                (float(gxy[0]), float(gxy[1])),
            )
        )
    return out


def _explicit(scenario: Scenario, n: int, kind: str | RobotConfig | None) -> list[TrialRobot]:
    entries = scenario.spec.robots or []
    if n > len(entries):
        raise ScenarioError(
            f"{scenario.path}: robots: {n} robots asked for but the scenario lists {len(entries)}"
        )
    default = kind if kind is not None else scenario.default_kind
    cfgs: list[RobotConfig] = []
    for e in entries[:n]:
        cfg = _robot_config(e.kind if e.kind is not None else default)
        check_fit(scenario, cfg)
        cfgs.append(cfg)
    bodies = [_body(c) for c in cfgs]
    starts = np.array([e.start[:2] for e in entries[:n]], dtype=float)
    goals = np.array([e.goal for e in entries[:n]], dtype=float)
    for what, pts in (("start", starts), ("goal", goals)):
        for i, b in enumerate(bodies):
            if not free_mask(scenario, pts[i : i + 1], b.clearance)[0]:
                raise ScenarioError(
                    f"{scenario.path}: robots.{i}.{what}: ({pts[i, 0]:g}, {pts[i, 1]:g}) is not free space "
                    f"for a {b.kind}: closer than {b.clearance:.3g} m to a wall, or cut off from the "
                    "navigation graph"
                )
    pairs: Sequence[tuple[str, np.ndarray, str, np.ndarray]] = [("start", starts, "start", starts)]
    pairs = [*pairs, ("goal", goals, "goal", goals)]
    if scenario.spec.goals_clear_of_starts:
        pairs = [*pairs, ("goal", goals, "start", starts)]
    for wa, pa, wb, pb in pairs:
        for i in range(n):
            for j in range(n):
                if i == j or (wa == wb and j <= i):
                    continue
                need = bodies[i].clearance + bodies[j].clearance + SEPARATION_SLACK
                dist = math.hypot(*(pa[i] - pb[j]))
                if dist < need:
                    raise ScenarioError(
                        f"{scenario.path}: robots.{i}.{wa}: {dist:.3g} m from robots.{j}.{wb}, closer than "
                        f"the {need:.3g} m two footprints with margins need"
                    )
    return [
        TrialRobot(
            f"r{i}",
            cfgs[i].kind,
            (float(e.start[0]), float(e.start[1]), _wrap(e.start[2])),
            (float(e.goal[0]), float(e.goal[1])),
        )
        for i, e in enumerate(entries[:n])
    ]
