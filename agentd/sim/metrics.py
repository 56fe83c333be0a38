"""Episode metrics (DESIGN.md §3 "Metrics"): the same code for the simulator and the daemon harness.

:func:`episode_metrics` turns one :class:`~agentd.sim.record.EpisodeRecord` into a flat dict with
exactly the contract names of :data:`METRIC_NAMES` (values ``float`` or ``None``; fractions 0–1),
plus private keys (leading ``_``) that :func:`aggregate` consumes and drops; use
:func:`public_metrics` before printing a single episode as JSON. :func:`aggregate` averages over
trials (``makespan_s`` and ``flow_rate`` over successful episodes only) and pools the decide() times
of all episodes before taking percentiles.

Definitions (units: seconds, metres, m/s; positions are base-link positions in the map frame):

* *arrival* of robot i: the first sample with ‖p_i − goal_i‖ < ``success_radius``; from then on the
  robot is done (it no longer counts as standing still).
* ``success``: 1.0 when every robot arrived no later than ``time_limit`` and there was no collision.
* ``collisions``: new footprint contacts: rising edges (0 → 1) of every robot–robot pair's contact
  flag plus rising edges of every robot's robot–wall flag over all samples; a contact already
  present at t = 0 counts once.
* ``deadlock``: 1.0 when the episode ended because of :func:`deadlocked`.
* ``makespan_s``: arrival time of the last robot (successful episodes only, else None).
* ``flow_rate``: (N − 1) / (z · (t_N − t_1)) (1/(m·s)), t_i the first time robot i's base link
  crosses the gap line (linear interpolation within the step); None unless N ≥ 2, the scenario has
  a gap and every robot crossed it.
* ``time_still_s``: per robot, dt × the number of samples t ≥ 1 before its arrival with speed below
  0.01 m/s; mean over robots.
* ``delta_v``: per robot Σ_t |speed_t − speed_{t−1}| (m/s); mean over robots.
* ``velocity_changes``: per robot the number of steps with |speed_t − speed_{t−1}| > 0.1 m/s; mean
  over robots.
* ``sigma_agreement``: see :func:`sigma_agreement`; None for planners without σ.
* ``overrun_share``: ``rec.overruns`` (daemon harness), None in the simulator.
* ``cycle_ms_p50`` / ``cycle_ms_p99``: percentiles of the decide() wall times (ms), NaN ignored.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from agentd.sim.collision import WallGrid, boxes_hit_walls, oriented_boxes, pair_contact_flags
from agentd.sim.record import EpisodeRecord, SigmaView

#: The metric names of the contract, in report order.
METRIC_NAMES: tuple[str, ...] = (
    "success",
    "collisions",
    "deadlock",
    "makespan_s",
    "flow_rate",
    "time_still_s",
    "delta_v",
    "velocity_changes",
    "sigma_agreement",
    "overrun_share",
    "cycle_ms_p50",
    "cycle_ms_p99",
)

#: Below this speed (m/s) a robot stands still.
STILL_SPEED = 0.01
#: A cycle-to-cycle speed change larger than this (m/s) is a velocity change.
SPEED_CHANGE = 0.1
#: Deadlock: every active robot moved less than this (m) over the window (SocialGym: 100 steps).
DEADLOCK_MOTION = 0.25
#: Walls above this count are culled through a :class:`WallGrid` instead of brute force.
_GRID_MIN_WALLS = 64
#: Key of the raw decide() times (ms, finite values only) that :func:`aggregate` pools.
CYCLE_MS_KEY = "_cycle_ms"

Metrics = dict[str, Any]


# ---------------------------------------------------------------------------------------------
# building blocks


def arrival_indices(rec: EpisodeRecord) -> np.ndarray:
    """Sample index at which each robot first is within ``success_radius`` of its goal, shape (N,).

    −1 for a robot that never arrives.
    """
    pos = np.asarray(rec.poses, dtype=float)[..., :2]
    goals = np.asarray(rec.goals, dtype=float).reshape(1, -1, 2)
    inside = np.linalg.norm(pos - goals, axis=-1) < rec.success_radius  # NaN → False
    first = np.argmax(inside, axis=0)
    return np.where(inside.any(axis=0), first, -1)


@dataclass(frozen=True)
class ContactFlags:
    """Per-sample footprint contact flags of an episode.

    ``pair`` (T+1, P) for the robot pairs ``(pair_i[p], pair_j[p])`` (i < j); ``wall`` (T+1, N).
    """

    pair: np.ndarray
    pair_i: np.ndarray
    pair_j: np.ndarray
    wall: np.ndarray


def contact_flags(rec: EpisodeRecord, wall_index: WallGrid | None = None) -> ContactFlags:
    """Robot–robot and robot–wall contacts at every recorded sample (see :mod:`agentd.sim.collision`).

    ``wall_index`` defaults to a :class:`WallGrid` built here for maps of more than 64 segments.
    """
    poses = np.asarray(rec.poses, dtype=float)
    boxes = oriented_boxes(poses, rec.footprints)
    pair, ii, jj = pair_contact_flags(boxes)
    walls = np.asarray(rec.walls, dtype=float).reshape(-1, 4)
    if wall_index is None and len(walls) > _GRID_MIN_WALLS:
        wall_index = WallGrid(walls)
    wall = boxes_hit_walls(boxes, walls, wall_index)
    return ContactFlags(pair=pair, pair_i=ii, pair_j=jj, wall=wall)


def _rising(flags: np.ndarray) -> np.ndarray:
    """Rising edges (0 → 1) of boolean columns over axis 0; a flag set at sample 0 is one edge."""
    rise = np.zeros_like(flags)
    if len(flags):
        rise[0] = flags[0]
        rise[1:] = flags[1:] & ~flags[:-1]
    return rise


def count_new_contacts(flags: ContactFlags) -> int:
    """Number of new contacts: rising edges of all pair flags plus all robot–wall flags."""
    return int(_rising(flags.pair).sum() + _rising(flags.wall).sum())


@dataclass(frozen=True)
class CollisionEvent:
    """The start of one contact: at sample ``step`` (time ``t`` s), ``kind`` ``"robot"`` (robots ``a``
    and ``b``, indices) or ``"wall"`` (robot ``a``, ``b`` = −1), near map point ``(x, y)`` (m): the
    midpoint of the two base links, or the robot's base link."""

    step: int
    t: float
    kind: str
    a: int
    b: int
    x: float
    y: float


def collision_events(
    rec: EpisodeRecord, wall_index: WallGrid | None = None, flags: ContactFlags | None = None
) -> list[CollisionEvent]:
    """Every new contact of the episode (the events counted by ``collisions``), in time order."""
    if flags is None:
        flags = contact_flags(rec, wall_index)
    poses = np.asarray(rec.poses, dtype=float)
    events: list[CollisionEvent] = []
    for t, p in zip(*np.nonzero(_rising(flags.pair)), strict=True):
        i, j = int(flags.pair_i[p]), int(flags.pair_j[p])
        x, y = (poses[t, i, :2] + poses[t, j, :2]) / 2
        events.append(CollisionEvent(int(t), float(t * rec.dt), "robot", i, j, float(x), float(y)))
    for t, i in zip(*np.nonzero(_rising(flags.wall)), strict=True):
        x, y = poses[t, i, :2]
        events.append(CollisionEvent(int(t), float(t * rec.dt), "wall", int(i), -1, float(x), float(y)))
    events.sort(key=lambda e: (e.step, e.kind, e.a, e.b))
    return events


def gap_crossing_times(rec: EpisodeRecord) -> np.ndarray:
    """First time (s) each robot's base-link path crosses the gap segment, shape (N,); NaN if never.

    Each step's straight move p_t → p_{t+1} is intersected with the gap segment and the crossing
    time interpolated linearly within the step. All NaN when the record has no gap line.
    """
    n = rec.n_robots
    if rec.gap_line is None or rec.poses.shape[0] < 2:
        return np.full(n, np.nan)
    pos = np.asarray(rec.poses, dtype=float)[..., :2]
    a = np.asarray(rec.gap_line[0], dtype=float)
    e = np.asarray(rec.gap_line[1], dtype=float) - a
    p0 = pos[:-1]
    d = pos[1:] - p0
    w = a - p0
    denom = d[..., 0] * e[1] - d[..., 1] * e[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[..., 0] * e[1] - w[..., 1] * e[0]) / denom
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / denom
    hit = (denom != 0) & (s >= 0) & (s <= 1) & (u >= 0) & (u <= 1)
    first = np.argmax(hit, axis=0)
    cols = np.arange(n)
    times = (first + s[first, cols]) * rec.dt
    return np.where(hit.any(axis=0), times, np.nan)


def flow_rate(crossing_times: np.ndarray, gap_width: float | None) -> float | None:
    """(N − 1) / (z · (t_N − t_1)) in 1/(m·s), or None (fewer than 2 robots, no gap, a robot that
    never crossed, or all crossings at the same instant)."""
    times = np.asarray(crossing_times, dtype=float)
    if gap_width is None or gap_width <= 0 or len(times) < 2 or not np.isfinite(times).all():
        return None
    span = float(times.max() - times.min())
    if span <= 0:
        return None
    return (len(times) - 1) / (gap_width * span)


@dataclass(frozen=True)
class SigmaDisagreement:
    """One (step, zone) pair at which the members of a conflict set do not hold the same σ.

    ``kind``: ``"membership"`` when the holders' σ cover different robots, or a member holds no σ
    for the zone; ``"order"`` when every member holds a σ over the same robots, in different orders.
    ``orders``: each holder's σ (robot id → tuple of robot ids)."""

    step: int
    zone: str
    kind: str
    orders: Mapping[str, tuple[str, ...]]

    @property
    def first_differs(self) -> bool:
        """The holders disagree on who has the first turn (not only on the turns behind it)."""
        return len({o[0] for o in self.orders.values() if o}) > 1

    @property
    def claim_first(self) -> tuple[str, ...]:
        """The holders whose own σ gives them the first turn. Two or more means two robots each
        believe the turn to go is theirs: the conflict that σ exists to prevent."""
        return tuple(sorted(rid for rid, o in self.orders.items() if o and o[0] == rid))

    @property
    def both_ahead(self) -> tuple[tuple[str, str], ...]:
        """The pairs (a, b), a < b, of holders that each put themselves ahead of the other in their
        own σ: both would go before the other, at whatever turn. (Two robots that each put the other
        ahead would both wait: slower, not unsafe, and not listed.)"""
        pos = {rid: {r: q for q, r in enumerate(o)} for rid, o in self.orders.items()}
        out = []
        for a, b in itertools.combinations(sorted(pos), 2):
            pa, pb = pos[a], pos[b]
            if b in pa and a in pb and pa[a] < pa[b] and pb[b] < pb[a]:
                out.append((a, b))
        return tuple(out)


def sigma_disagreements(
    sigma_views: Sequence[Sequence[Mapping[str, SigmaView]]], robot_ids: Sequence[str]
) -> tuple[int, list[SigmaDisagreement]]:
    """The (step, zone) pairs counted by :func:`sigma_agreement`, and those that disagree.

    At step t, for zone z, the *holders* are the robots whose view dict has z, and the *members*
    are all robot ids that appear in any holder's σ for z. The pair is counted when at least two
    members are holders; it agrees when every member is a holder and all holders' tuples for z are
    identical (a member without a view, e.g. one that does not see the conflict, is a disagreement).
    Returns (number counted, the disagreements in step order).
    """
    counted = 0
    out: list[SigmaDisagreement] = []
    for step, views in enumerate(sigma_views):
        zones: set[str] = set()
        for v in views:
            zones.update(v)
        for z in sorted(zones):
            held = {robot_ids[i]: tuple(v[z]) for i, v in enumerate(views) if z in v and i < len(robot_ids)}
            members = {rid for sigma in held.values() for rid in sigma}
            if sum(1 for rid in members if rid in held) < 2:
                continue
            counted += 1
            if members.issubset(held) and len(set(held.values())) == 1:
                continue
            same_robots = members.issubset(held) and len({frozenset(o) for o in held.values()}) == 1
            out.append(SigmaDisagreement(step, z, "order" if same_robots else "membership", held))
    return counted, out


def sigma_agreement(
    sigma_views: Sequence[Sequence[Mapping[str, SigmaView]]], robot_ids: Sequence[str]
) -> float | None:
    """Fraction of (step, zone) pairs at which every member of the conflict set holds the same σ
    (the pairs and the rule: :func:`sigma_disagreements`). None when ``sigma_views`` is empty or
    nothing was counted.
    """
    counted, bad = sigma_disagreements(sigma_views, robot_ids)
    return (counted - len(bad)) / counted if counted else None


def deadlocked(recent_positions: np.ndarray, active: np.ndarray, min_motion: float = DEADLOCK_MOTION) -> bool:
    """SocialGym's deadlock rule, used online by the simulator.

    ``recent_positions`` (W, N, 2) base-link positions (m) over the window (W samples, W − 1 steps;
    2.5 s at dt 0.025 s is 101 samples); ``active`` (N,) bool, robots not yet arrived. True when at
    least one robot is active and every active robot's path length over the window (the sum of its
    per-step displacements) is below ``min_motion`` (m). False for a window of fewer than 2 samples.
    """
    pos = np.asarray(recent_positions, dtype=float)
    act = np.asarray(active, dtype=bool)
    if pos.shape[0] < 2 or not act.any():
        return False
    moved = np.linalg.norm(np.diff(pos[:, act], axis=0), axis=-1).sum(axis=0)
    return bool((moved < min_motion).all())


# ---------------------------------------------------------------------------------------------
# per episode and over trials


def episode_metrics(rec: EpisodeRecord, wall_index: WallGrid | None = None) -> Metrics:
    """All contract metrics of one episode (see the module docstring for the definitions).

    Returns the :data:`METRIC_NAMES` keys (``float`` or ``None``) plus :data:`CYCLE_MS_KEY`, the
    finite decide() times (ms, 1-D array) for pooled percentiles in :func:`aggregate`.
    ``wall_index``: optional :class:`WallGrid` of ``rec.walls`` (built here for large maps).
    """
    n = rec.n_robots
    dt = float(rec.dt)
    speeds = np.asarray(rec.speeds, dtype=float)
    t_len = speeds.shape[0]

    arr = arrival_indices(rec)
    arrived = (arr >= 0) & (arr * dt <= rec.time_limit + 1e-9)
    all_arrived = bool(arrived.all())

    flags = contact_flags(rec, wall_index)
    collisions = count_new_contacts(flags)
    success = all_arrived and collisions == 0
    makespan = float(arr.max() * dt) if success and n else None

    # time still: samples 1 .. arrival−1 (or 1 .. T if never arrived) with speed < STILL_SPEED
    idx = np.arange(t_len)[:, None]
    end = np.where(arr >= 0, arr, t_len)[None, :]
    still = (idx >= 1) & (idx < end) & (speeds < STILL_SPEED)
    time_still = float(still.sum(axis=0).mean() * dt) if n else 0.0

    dv = np.abs(np.diff(speeds, axis=0))
    delta_v = float(np.nansum(dv, axis=0).mean()) if n else 0.0
    vchanges = float((dv > SPEED_CHANGE).sum(axis=0).mean()) if n else 0.0

    fr = flow_rate(gap_crossing_times(rec), rec.gap_width) if n >= 2 else None
    agreement = sigma_agreement(rec.sigma_views, rec.robot_ids) if rec.sigma_views else None

    if rec.decide_ms is not None:
        ms = np.asarray(rec.decide_ms, dtype=float).ravel()
        ms = ms[np.isfinite(ms)]
    else:
        ms = np.zeros(0)
    p50 = float(np.percentile(ms, 50)) if len(ms) else None
    p99 = float(np.percentile(ms, 99)) if len(ms) else None

    return {
        "success": 1.0 if success else 0.0,
        "collisions": float(collisions),
        "deadlock": 1.0 if rec.ended_by == "deadlock" else 0.0,
        "makespan_s": makespan,
        "flow_rate": fr,
        "time_still_s": time_still,
        "delta_v": delta_v,
        "velocity_changes": vchanges,
        "sigma_agreement": agreement,
        "overrun_share": None if rec.overruns is None else float(rec.overruns),
        "cycle_ms_p50": p50,
        "cycle_ms_p99": p99,
        CYCLE_MS_KEY: ms,
    }


def public_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """``metrics`` without its private (leading ``_``) keys: what goes into ``--json``."""
    return {k: v for k, v in metrics.items() if not k.startswith("_")}


def _mean(values: Sequence[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return sum(vals) / len(vals) if vals else None


def aggregate(per_episode: Sequence[Mapping[str, Any]]) -> Metrics:
    """Average per-episode metrics over trials.

    * ``episodes``: number of episodes; ``success``: fraction (0–1) of successful episodes.
    * ``makespan_s``, ``flow_rate``: mean over successful episodes with a value; None if none.
    * ``cycle_ms_p50`` / ``cycle_ms_p99``: percentiles of the pooled decide() times of all episodes
      (the private :data:`CYCLE_MS_KEY` arrays) when every episode carries them, else the mean of
      the per-episode values.
    * every other metric (and any extra numeric key): mean over the episodes where it is not None;
      None if it is None everywhere.

    Private keys are dropped from the result.
    """
    eps = list(per_episode)
    out: Metrics = {"episodes": len(eps)}
    succeeded = [e for e in eps if e.get("success") == 1.0]
    pooled: np.ndarray | None = None
    if eps and all(CYCLE_MS_KEY in e for e in eps):
        pooled = np.concatenate([np.asarray(e[CYCLE_MS_KEY], dtype=float).ravel() for e in eps])
        pooled = pooled[np.isfinite(pooled)]
    keys = list(METRIC_NAMES)
    for e in eps:
        keys.extend(k for k in e if k not in keys and not k.startswith("_") and k != "episodes")
    for k in keys:
        if k in ("makespan_s", "flow_rate"):
            out[k] = _mean([e.get(k) for e in succeeded])
        elif k in ("cycle_ms_p50", "cycle_ms_p99") and pooled is not None:
            q = 50 if k == "cycle_ms_p50" else 99
            out[k] = float(np.percentile(pooled, q)) if len(pooled) else None
        else:
            vals = [e.get(k) for e in eps]
            if all(v is None or isinstance(v, int | float) for v in vals):
                out[k] = _mean(vals)
    return out
