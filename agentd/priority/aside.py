"""Stand aside: where a robot waits for an oncoming flow at a passage, so that the flow can get out.

A passage (a door, a corridor) is one lane. A robot whose turn comes after a robot coming the
other way through it must wait; waiting right in front of the mouth, it blocks the very robot it
waits for, which cannot leave the passage (the hallway: robots that start at the corridor mouth
held the whole oncoming batch inside the corridor for 15 s, and with 8 robots for good). So such
a robot waits **beside the mouth, out of the exit lane**: at a holding spot a little back from
the zone's edge and offset sideways by the two robots' half widths plus a clearance. When the
one robot it still waits for is about to come out (within ``READY_DIST`` of the mouth), it *steps up*
beside the mouth (:func:`ready_spot`), still out of the exit lane, so that it can follow that
robot in as soon as it is out. Nobody stands aside for a robot already out of the mouth
(:func:`still_to_come`): it is beside the waiting robot, not in its way.

Everything here is a private choice of the waiting robot (where it waits), made from what it
observes; σ is not changed by it. The choice is sticky (:class:`Hold`) so that a robot turning
away from the zone to reach its spot, and leaving the conflict set meanwhile, keeps going there
while the oncoming robots are still in the zone's conflict set.

Frames and units: map frame, metres, radians.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from agentd.priority.conflict import Fleet, inside_zone, zone_edges
from agentd.priority.sigma import FOLLOW_COS, Conflict

#: Start standing aside only this close (m) to the zone (or inside it).
HOLD_REACH = 2.0
#: The holding spots lie this far (m) back from the zone's edge, along the way in ...
HOLD_BACK = (0.8, 1.4)
#: ... and this much (m) beyond the two robots' half widths to the side of the lane.
HOLD_CLEAR = 0.6
#: A robot within this distance (m) of a spot is there (it then only turns to face the lane).
HOLD_TOL = 0.15
#: The speed (m/s) to move to a holding spot at.
HOLD_SPEED = 0.5
#: A spot with another robot within this distance (m) of it is taken.
HOLD_TAKEN = 0.45
#: A robot whose wait has ended heads for the lane (:attr:`Hold.lane`) for at most this long (s).
REJOIN_S = 4.0
#: Once the one robot it still waits for is within this distance (m) of the mouth (the last of the
#: oncoming flow is about to come out), a robot standing aside at its spot steps up beside the mouth
#: (with more still to come out, it would stand in their way to their goals) ...
READY_DIST = 3.0
#: ... to a spot its footprint's radius plus its obstacle margin plus this (m) back from the zone's
#: edge (clear of the wall the mouth is in), on the same side and as far off the axis ...
READY_ROOM = 0.15
#: ... and stops within this distance (m) of it (the step up is short: a looser tolerance would end it
#: before it began).
READY_TOL = 0.08


@dataclass(frozen=True, slots=True)
class Hold:
    """Standing aside at ``zone``: ``entry`` the mouth (m) where the robot's way enters the zone,
    ``inward`` the direction (rad) into the zone there, ``spot`` where it waits (m), ``lane`` the
    point on the lane's axis (m) it faces while it waits and drives to first when the wait ends
    (see :meth:`at`), ``ready`` whether it has stepped up (see :func:`ready_spot`)."""

    zone: str
    entry: tuple[float, float]
    inward: float
    spot: tuple[float, float]
    lane: tuple[float, float]
    ready: bool = False

    def reached(self, xy) -> bool:
        """True when a robot at ``xy`` (m) is at :attr:`spot`: within ``READY_TOL`` of a step-up
        spot, ``HOLD_TOL`` of another."""
        tol = READY_TOL if self.ready else HOLD_TOL
        return math.hypot(float(xy[0]) - self.spot[0], float(xy[1]) - self.spot[1]) <= tol

    @classmethod
    def at(cls, zone: str, entry: np.ndarray, inward: float, spot: np.ndarray) -> Hold:
        """A hold at ``spot``. Its lane point is on the axis half as far back from the mouth as the
        spot: facing it, the robot keeps the zone within its heading tolerance (and so its place in
        the conflict set); driving there first, it turns into the lane where there is room
        (straight from the spot to the mouth it would graze the jamb)."""
        u = np.array([math.cos(inward), math.sin(inward)])
        lane = entry + 0.5 * float((spot - entry) @ u) * u
        return cls(zone, _xy(entry), inward, _xy(spot), _xy(lane))

    def moved_to(self, spot: np.ndarray, ready: bool) -> Hold:
        """The same hold (mouth, lane point) at another spot."""
        return Hold(self.zone, self.entry, self.inward, _xy(spot), self.lane, ready)


def _xy(p: np.ndarray) -> tuple[float, float]:
    return float(p[0]), float(p[1])


def oncoming(conflict: Conflict, fleet: Fleet, me: int, direction: float) -> list[int]:
    """The robots (fleet indices) whose turn comes before ``me``'s (every member, if ``me`` is not
    one) that are ahead of ``me`` along ``direction`` (rad) and head against it (more than 135°
    off): they will come through the passage toward ``me``."""
    order = conflict.order
    ahead_of_me = order[: order.index(me)] if me in order else order
    c, s = math.cos(direction), math.sin(direction)
    out = []
    for j in ahead_of_me:
        if j == me or math.cos(float(fleet.heading[j]) - direction) >= -FOLLOW_COS:
            continue
        dx, dy = fleet.xy[j] - fleet.xy[me]
        if dx * c + dy * s > 0.0:
            out.append(j)
    return out


def oncoming_ahead(conflict: Conflict, fleet: Fleet, me: int, direction: float) -> bool:
    """True when some robot is :func:`oncoming` toward ``me``."""
    return bool(oncoming(conflict, fleet, me, direction))


def depth_in(entry: np.ndarray, inward: float, xy: np.ndarray) -> float:
    """How far (m) a robot at ``xy`` is beyond the mouth ``entry`` along the way in ``inward``
    (rad): positive inside the passage, negative out on this side."""
    return math.cos(inward) * (float(xy[0]) - float(entry[0])) + math.sin(inward) * (
        float(xy[1]) - float(entry[1])
    )


def still_to_come(entry: np.ndarray, inward: float, xy: np.ndarray) -> bool:
    """True when a robot at ``xy`` (m) is still in the passage beyond the mouth ``entry`` along the
    way in ``inward`` (rad): not yet out. One already out beside the mouth is not waited for beside
    it (doorway-swap 3, trial 22: a robot at the mouth turned about toward its spot for one that
    had just come out, lost the hold as that one left, and turned back: 2.5 s on the spot)."""
    return depth_in(entry, inward, xy) > 0.0


def about_out(hold: Hold, xy: np.ndarray) -> bool:
    """True when the robot at ``xy`` (m), the last one ``hold`` waits for, is within ``READY_DIST``
    of the mouth along the way in: it is about to come out."""
    return depth_in(hold.entry, hold.inward, xy) <= READY_DIST


def ready_spot(hold: Hold, room: float) -> np.ndarray:
    """Where a robot standing aside at ``hold`` steps up to when the last robot it waits for is
    about to come out: ``room`` (m: its footprint's radius plus obstacle margin) plus
    ``READY_ROOM`` back from the zone's edge, on its side of the lane and as far off the axis as
    its spot. It is still out of the exit lane, and its way in is shorter: it can
    follow the last oncoming robot in as soon as that one is out, instead of standing still until
    then (SocialGym's deadlock rule, every robot not yet arrived still for 2.5 s, ended hallway 5
    episodes just as the last oncoming robot arrived)."""
    u = np.array([math.cos(hold.inward), math.sin(hold.inward)])
    left = np.array([-u[1], u[0]])
    e = np.asarray(hold.entry)
    off = float((np.asarray(hold.spot) - e) @ left)
    return e - (room + READY_ROOM) * u + off * left


def entry_of(zone, way: np.ndarray, here: np.ndarray, heading: float) -> tuple[np.ndarray, float] | None:
    """The mouth (m) through which the robot's way (k, 2) from ``here`` enters ``zone``, and the
    inward normal (rad) of the edge it crosses: the lane's axis, along which the oncoming robots
    come out (the way itself may cut across the edge off the axis; see :func:`_mouth`). A robot
    already inside steps back from ``here`` against its heading to the zone's edge. None when the
    way does not enter the zone (or the edge is not found within 3 m)."""
    if inside_zone(zone, here[None, :])[0]:
        u = np.array([math.cos(heading), math.sin(heading)])
        back = here[None, :] - np.arange(0.0, 3.0, 0.05)[:, None] * u[None, :]
        out = np.flatnonzero(~inside_zone(zone, back))
        if out.size == 0:
            return None
        a, b = back[int(out[0])], back[int(out[0]) - 1]
    else:
        k = np.flatnonzero(inside_zone(zone, way))
        if k.size == 0 or k[0] == 0:
            return None
        a, b = way[k[0] - 1], way[k[0]]
    for _ in range(12):  # bisect the crossing: a outside, b inside
        m = 0.5 * (a + b)
        if inside_zone(zone, m[None, :])[0]:
            b = m
        else:
            a = m
    return _mouth(zone, b)


def _mouth(zone, point: np.ndarray) -> tuple[np.ndarray, float]:
    """The mouth of ``zone`` on its edge nearest ``point`` (on the boundary): the foot of the zone
    centroid on that edge (the lane's axis, wherever the way cut across the edge; clamped to the
    edge) and the edge's inward normal (rad)."""
    poly, e, len2 = zone_edges(zone)
    t = np.clip(np.einsum("pk,pk->p", point[None, :] - poly, e) / len2, 0.0, 1.0)
    k = int(np.argmin(np.hypot(*(poly + t[:, None] * e - point[None, :]).T)))
    ex, ey = e[k]
    n = np.array([-ey, ex]) / max(math.hypot(ex, ey), 1e-12)
    if not inside_zone(zone, (point + 0.02 * n)[None, :])[0]:
        n = -n
    tc = min(max(float((np.asarray(zone.centroid, dtype=float) - poly[k]) @ e[k] / len2[k]), 0.0), 1.0)
    return poly[k] + tc * e[k], math.atan2(float(n[1]), float(n[0]))


def spots(entry: np.ndarray, inward: float, side: float) -> list[np.ndarray]:
    """The holding spots (m) beside a mouth at ``entry`` entered in direction ``inward``: right
    then left of the way in, near then farther back, ``side`` m off its line."""
    u = np.array([math.cos(inward), math.sin(inward)])
    left = np.array([-u[1], u[0]])
    return [entry - b * u + sgn * side * left for b in HOLD_BACK for sgn in (-1.0, 1.0)]


def taken(p: np.ndarray, others_xy: np.ndarray) -> bool:
    """True when another robot (``others_xy`` (k, 2), m) is within ``HOLD_TAKEN`` of ``p``."""
    return bool(others_xy.size) and float(np.min(np.hypot(*(others_xy - p).T))) < HOLD_TAKEN


def choose_spot(
    candidates: list[np.ndarray],
    here: np.ndarray,
    others_xy: np.ndarray,
    free: Callable[[np.ndarray], bool],
) -> np.ndarray | None:
    """The candidate nearest ``here`` that ``free`` accepts (no wall there) and no other robot
    (``others_xy`` (k, 2)) has taken; None if there is none."""
    best, best_d = None, math.inf
    for p in candidates:
        if taken(p, others_xy) or not free(p):
            continue
        d = float(np.hypot(*(p - here)))
        if d < best_d:
            best, best_d = p, d
    return best
