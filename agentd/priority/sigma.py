"""Decentralized σ: every robot in a conflict computes the same priority order from observations.

No bids go on the wire. Each robot's valuation ζ is a **public function of its observable state**:
how soon it reaches the zone's conflict point (the zone centroid),

    ζ_i = exp(−s_i / V_i),

with s_i the distance to the conflict point (negative once the point is behind it) and V_i its
gossiped max speed. A robot bids its own ζ truthfully (dominant in the auction, see
``agentd.priority.auction``) and uses the same function on the others' observed states as their
proxy bids, so every member ranks the same numbers and — with the deterministic tie-break by robot
id — gets the same σ.

σ holds steady: robots already **committed** to the zone (inside it, or unable to stop before it,
and not backing up) keep their turn, in the order they committed, ahead of everyone who is not; a
robot that clears the zone leaves C and everyone behind moves up; a newcomer joins behind the
committed robots. Because the lower turns are slowed down by the speed policy, the order the
valuations give is self-reinforcing: a robot behind never catches up on the valuation of the robot
ahead.

Robots evaluate **their own state as they published it** (the state others see), not their fresher
local one, so all members rank identical inputs under the default sensing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agentd.priority.auction import allocate
from agentd.priority.conflict import EXIT_INSIDE, Fleet, progress_to_point, zone_view
from agentd.world.zones import PASSAGE


@dataclass(frozen=True, slots=True)
class Conflict:
    """One zone's conflict as a robot sees it: members' fleet indices in turn order, their
    progress s (m) to the conflict point and their valuations ζ."""

    zone: str
    order: tuple[int, ...]
    progress: np.ndarray  # (m,) for the whole fleet
    valuation: np.ndarray  # (m,) for the whole fleet
    committed: np.ndarray  # (m,) bool for the whole fleet
    distance: np.ndarray | None = None  # (m,) distance to the zone (0 inside), m
    tied: frozenset[frozenset[str]] = frozenset()  # members whose bids count as equal
    kind: str = PASSAGE  # the zone's kind ("passage", "junction", ...): speed policies may differ


def valuations(progress: np.ndarray, max_speed: np.ndarray) -> np.ndarray:
    """ζ = exp(−s/V): the public valuation (1 at the conflict point, larger once past it)."""
    return np.exp(-np.minimum(np.maximum(progress / np.maximum(max_speed, 1e-3), -300.0), 300.0))


#: Deceleration (m/s²) every robot assumes for every robot when judging "unable to stop before the
#: zone": a public constant, because decelerations are not gossiped and all must judge alike.
COMMIT_DECEL = 2.0
#: A robot within its stopping distance plus this (m) of the zone is committed ...
COMMIT_SLACK = 0.05
#: ... and a committed one stays committed until it is this much (m) farther off (hysteresis).
COMMIT_HYST = 0.15
#: Robots whose times to the conflict point differ by less than this (s) bid alike (see rank) ...
TIE_ENTER_S = 0.05
#: ... and stay tied until they differ by this much (s).
TIE_EXIT_S = 0.08
#: Lateral offset (m) within which a robot ahead heading the same way is in the same lane.
QUEUE_LATERAL = 0.6
#: cos of the largest heading difference of two robots "going the same way"
FOLLOW_COS = math.cos(math.radians(45.0))


def conflict_order(
    zone,
    fleet: Fleet,
    detect_dist: float,
    heading_tol: float,
    prev_committed: tuple[str, ...] = (),
    prev_members: frozenset[str] | tuple[str, ...] = (),
    prev_tied: frozenset[frozenset[str]] = frozenset(),
) -> Conflict | None:
    """The turn order of the conflict set of ``zone``, or None when nobody is in it.

    ``prev_committed``: the committed robots of the last cycle in turn order; those still committed
    keep that order, robots committed since join behind them by valuation, and the robots not yet
    committed follow, ranked by valuation. ``prev_members``: last cycle's conflict set (membership
    hysteresis, see ``agentd.priority.conflict``); ``prev_tied``: last cycle's tie groups
    (see :func:`rank`).
    """
    index = {rid: i for i, rid in enumerate(fleet.ids)}
    was = None
    if prev_members:
        was = np.zeros(len(fleet.ids), dtype=bool)
        was[[index[r] for r in prev_members if r in index]] = True
    view = zone_view(zone, fleet, detect_dist, heading_tol, was)
    members = np.flatnonzero(view.member)
    if members.size == 0:
        return None
    s = progress_to_point(fleet, zone.centroid, view.inside | (view.distance <= EXIT_INSIDE))
    zeta = valuations(s, fleet.max_speed)
    stop = fleet.speed**2 / (2.0 * COMMIT_DECEL) + COMMIT_SLACK
    # a robot backing up (out of the way, or off a jamb) is not committed, even inside the zone: it
    # has given up its turn, and re-commits behind the robots committed meanwhile. Without this, the
    # robots that saw it commit keep its old turn while one that starts watching it now does not
    # (doorway 10, trial 24: r5 backed off the jamb, r6 went through, r8 then joined: 0.957 agreement)
    forward = view.member & ~fleet.reversing
    committed = forward & (view.inside | (view.distance <= stop))
    if prev_committed:
        was_c = np.zeros(len(fleet.ids), dtype=bool)
        was_c[[index[r] for r in prev_committed if r in index]] = True
        committed |= forward & was_c & (view.distance <= stop + COMMIT_HYST)
    kept = [index[r] for r in prev_committed if r in index and committed[index[r]]]
    kept_set = set(kept)
    new_committed = np.array([i for i in members if committed[i] and i not in kept_set], dtype=int)
    waiting = members[~committed[members]]
    order: list[int] = list(kept)
    tied: list[frozenset[str]] = []
    v = np.maximum(fleet.max_speed, 1e-3)
    # the robots that commit in the same cycle go by how soon they reach the conflict point; the
    # waiting ones by how soon they reach the zone (robots held at the same stop line then bid
    # exactly alike, and the auction's tie-break, not observation noise, orders them)
    ranked, groups = rank(new_committed, s / v, fleet, prev_tied)
    order += ranked
    tied += groups
    # the waiting robots: a head-on zone is not turned round while robots of the flow through it
    # are still waiting (one switch of direction per batch, not per robot: each switch costs the
    # time for the zone to empty); everyone else, crossing flows included, goes by valuation
    later = _oncoming_to_flow(waiting, order, fleet)
    for group in (waiting[~later], waiting[later]):
        ranked, groups = rank(group, view.distance / v, fleet, prev_tied)
        order += ranked
        tied += groups
    return Conflict(
        zone.name, tuple(order), s, zeta, committed, view.distance, frozenset(tied), zone.kind
    )


def _oncoming_to_flow(waiting: np.ndarray, order: list[int], fleet: Fleet) -> np.ndarray:
    """(k,) bool: which ``waiting`` robots head against the flow through the zone, the direction of
    the last committed robot in ``order`` (none without one). Public: headings are observed."""
    if not order or waiting.size == 0:
        return np.zeros(waiting.size, dtype=bool)
    flow = float(fleet.heading[order[-1]])
    return np.cos(fleet.heading[waiting] - flow) < -FOLLOW_COS


def _queue_precedence(group: np.ndarray, fleet: Fleet) -> np.ndarray:
    """(k, k) bool: ``[a, b]`` when robot ``group[a]`` is ahead of ``group[b]`` in the same lane
    (heading the same way, in front of it by at least their half lengths and laterally within
    their footprints' reach): ``b`` cannot pass ``a``, so ``b`` never goes first."""
    xy = fleet.xy[group]
    th = fleet.heading[group]
    c, sn = np.cos(th), np.sin(th)
    rel = xy[:, None, :] - xy[None, :, :]  # rel[a, b] = xy_a − xy_b
    ahead = rel[..., 0] * c[None, :] + rel[..., 1] * sn[None, :]  # along b's heading
    side = np.abs(-rel[..., 0] * sn[None, :] + rel[..., 1] * c[None, :])
    length = fleet.length[group]
    same_way = np.cos(th[:, None] - th[None, :]) > FOLLOW_COS
    return same_way & (ahead >= 0.5 * (length[:, None] + length[None, :])) & (side < QUEUE_LATERAL)


def _tie_groups(
    group: np.ndarray, key: np.ndarray, ids: tuple[str, ...], prev_tied: frozenset[frozenset[str]]
) -> np.ndarray:
    """Tie-group label (k,) of every robot of ``group``: single linkage over the pairs whose keys
    differ by less than ``TIE_ENTER_S``, or by less than ``TIE_EXIT_S`` if they were tied last cycle
    (a narrow hysteresis band, a few times the filtered noise)."""
    k = len(group)
    kg = key[group]
    gap = np.abs(kg[:, None] - kg[None, :])
    link = gap < TIE_ENTER_S
    if prev_tied:
        label = {rid: n for n, g in enumerate(prev_tied) for rid in g}
        was = np.array([label.get(ids[i], -1 - j) for j, i in enumerate(group)])
        link |= (gap < TIE_EXIT_S) & (was[:, None] == was[None, :])
    comp = np.arange(k)
    for _ in range(k):  # label propagation to the smallest index of each component
        new = np.minimum(np.min(np.where(link, comp[None, :], k), axis=1), comp)
        if np.array_equal(new, comp):
            break
        comp = new
    return comp


def rank(
    group: np.ndarray, key: np.ndarray, fleet: Fleet, prev_tied: frozenset[frozenset[str]] = frozenset()
) -> tuple[list[int], list[frozenset[str]]]:
    """Turn order of the robots ``group`` (fleet indices) and their tie groups.

    The auction's allocation on the bids ζ = exp(−key), key the time to the conflict point (s),
    made robust to observation noise: every robot sees its own noisy copy of the others, so bids
    closer than the noise cannot be ranked alike by all. Robots whose keys are within
    ``TIE_ENTER_S`` of each other (chained; with a narrow exit hysteresis to ``TIE_EXIT_S``) are
    tied: each bids the best ζ of its tie group, and the auction's deterministic tie-break (robot
    id) orders them. This is a function of the current observations except inside the narrow
    hysteresis band, so robots whose memories differ converge to the same order.

    A queue stays a queue: a robot never goes before a robot ahead of it in its lane
    (:func:`_queue_precedence`), which it could not pass anyway.
    """
    if group.size == 0:
        return [], []
    ids = fleet.ids
    comp = _tie_groups(group, key, ids, prev_tied)
    best = np.full(len(group), np.inf)
    np.minimum.at(best, comp, key[group])
    bids = np.exp(-np.minimum(np.maximum(best[comp], -300.0), 300.0))
    order = allocate(bids.tolist(), [ids[i] for i in group])  # positions into group
    groups = [frozenset(ids[group[j]] for j in np.flatnonzero(comp == c)) for c in np.unique(comp)]
    groups = [g for g in groups if len(g) > 1]
    if len(group) > 1:
        queue = _queue_precedence(group, fleet)
        if queue.any():
            order = _respect_queues(order, queue)
    return [int(group[j]) for j in order], groups


def _respect_queues(order: list[int], queue: np.ndarray) -> list[int]:
    """``order`` (positions) reordered so that ``a`` comes before ``b`` whenever ``queue[a, b]``,
    otherwise as stable as possible: repeatedly take the first robot nobody unplaced must precede."""
    left = list(order)
    out: list[int] = []
    while left:
        sub = queue[np.ix_(left, left)]
        free = np.flatnonzero(~sub.any(axis=0))
        n = int(free[0]) if free.size else 0  # a cycle cannot happen (strictly ahead); be safe
        out.append(left.pop(n))
    return out
