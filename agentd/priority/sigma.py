"""Decentralized σ: every robot in a conflict computes the same priority order from observations.

No bids go on the wire. Each robot's valuation ζ is a **public function of its observable state**:
how soon it reaches the zone's conflict point (the zone centroid),

    ζ_i = exp(−s_i / V_i),

with s_i the distance to the conflict point (negative once the point is behind it) and V_i its
gossiped max speed. A robot bids its own ζ truthfully (dominant in the auction, see
``agentd.priority.auction``) and uses the same function on the others' observed states as their
proxy bids, so every member ranks the same numbers and — with the deterministic tie-break by robot
id — gets the same σ.

σ holds steady: robots already **committed** to the zone (inside it, or unable to stop before it)
keep their turn, in the order they committed, ahead of everyone who is not; a robot that clears the
zone leaves C and everyone behind moves up; a newcomer joins behind the committed robots. Because
the lower turns are slowed down by the speed policy, the order the valuations give is
self-reinforcing: a robot behind never catches up on the valuation of the robot ahead.

Robots evaluate **their own state as they published it** (the state others see), not their fresher
local one, so all members rank identical inputs under the default sensing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agentd.priority.auction import allocate
from agentd.priority.conflict import Fleet, progress_to_point, zone_view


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


def valuations(progress: np.ndarray, max_speed: np.ndarray) -> np.ndarray:
    """ζ = exp(−s/V): the public valuation (1 at the conflict point, larger once past it)."""
    return np.exp(-np.clip(progress / np.maximum(max_speed, 1e-3), -300.0, 300.0))


#: Deceleration (m/s²) every robot assumes for every robot when judging "unable to stop before the
#: zone": a public constant, because decelerations are not gossiped and all must judge alike.
COMMIT_DECEL = 2.0


def conflict_order(
    zone, fleet: Fleet, detect_dist: float, heading_tol: float, prev_committed: tuple[str, ...] = ()
) -> Conflict | None:
    """The turn order of the conflict set of ``zone``, or None when nobody is in it.

    ``prev_committed``: the committed robots of the last cycle in turn order; those still committed
    keep that order, robots committed since join behind them by valuation, and the robots not yet
    committed follow, ranked by valuation.
    """
    view = zone_view(zone, fleet, detect_dist, heading_tol)
    members = np.flatnonzero(view.member)
    if members.size == 0:
        return None
    s = progress_to_point(fleet, zone.centroid)
    zeta = valuations(s, fleet.max_speed)
    committed = view.member & (view.inside | (view.distance <= fleet.speed**2 / (2.0 * COMMIT_DECEL) + 0.05))
    index = {rid: i for i, rid in enumerate(fleet.ids)}
    kept = [index[r] for r in prev_committed if r in index and committed[index[r]]]
    kept_set = set(kept)
    new_committed = np.array([i for i in members if committed[i] and i not in kept_set], dtype=int)
    waiting = members[~committed[members]]
    order: list[int] = list(kept)
    for group in (new_committed, waiting):
        ranked = allocate(zeta[group].tolist(), [fleet.ids[i] for i in group])
        order += [int(group[k]) for k in ranked]
    return Conflict(zone.name, tuple(order), s, zeta, committed, view.distance)
