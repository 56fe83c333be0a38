"""One common stamp for everyone's state, so that observers with different-age copies agree.

Messages reach different robots with different delays (latency jitter): one observer holds a
robot's state of 100 ms ago, another one of 150 ms ago. Extrapolated to the reference time along
the observed twist, the two copies differ by what the twist did not predict: a robot braking into
a turn (yaw rate 2.1 → 0.2 rad/s in five cycles) comes out 8° apart at two observers, and a
heading test against the zone then puts it in one observer's conflict set and not in the other's
(doorway, 5 robots, ``--sensing jitter``, trials 0-2: σ agreement 0.969, 0.928 and 0.916; with
the common stamp 1.000 each).

So every robot first brings every state to one **common stamp** ``t − D``, old enough that every
observer has received a state at or after it, and only then extrapolates the states it holds (all
of that same stamp) to the reference time:

* ``D`` (:func:`reference_delay`) is the largest delay with which a message arrived over the
  last ``DELAY_WINDOW_S``, rounded up to whole control periods (at most ``DELAY_MAX_S``): the
  network's latency plus its jitter, the same at every observer once it has seen a second of
  traffic. Delays of messages as they arrive, not ages of the states held: a robot whose
  messages were lost for a few cycles (each observer loses different ones) would otherwise set a
  different D at every observer, and observers judging at different stamps disagree as much as
  without a common stamp (doorway 10 under ``faulty``, 5 % lost: σ agreement 0.82). Nor the
  median delay: with messages 100-150 ms late, ten robots' median is 125 ms, and every state
  still on its way at that stamp is extrapolated again (intersection 10 under ``jitter``: 0.953,
  against 1.0000 with the largest). The common stamp never goes back: when ``D`` grows, it waits.
* A robot's state at ``t − D`` (:func:`state_at`) is the received state of that stamp if there is
  one (every state that arrived counts, also one that came after a newer one:
  ``Observation.arrived``), else interpolated between the two received states around it (robots
  whose cycles are not in step, or a lost message), else the latest one (not heard from for longer
  than ``D``: taken as it is, as before). Interpolation over a cycle or two is exact to a
  millimetre and a fraction of a degree; extrapolation over a jitter is not.

Under a constant latency (the default sensing, or 2 cm noise with 100 ms latency) every received
state is already of that stamp and nothing changes.
"""

from __future__ import annotations

import math

from agentd.core.geometry import wrap_angle
from agentd.core.types import Pose, RobotState, Twist

#: How long (s) the reference delay remembers the largest delay a message arrived with.
DELAY_WINDOW_S = 1.0
#: The longest common delay (s): a robot heard from later than this does not hold everyone back;
#: its state is extrapolated from the latest one received, as it would be without a common stamp.
DELAY_MAX_S = 0.25
#: Stamps closer than this (s) are the same stamp.
STAMP_EPS = 1e-6
#: Received states kept per robot (s before the reference stamp), to interpolate between.
KEEP_S = 0.5


def reference_delay(
    history: tuple[tuple[float, float], ...], t: float, ages: list[float], period: float = 0.0
) -> tuple[float | None, tuple[tuple[float, float], ...]]:
    """The common delay D (s) at time ``t`` (None before anything arrived) and the updated
    ``history`` of (time, delay) pairs, from ``ages``: the ages (s) of the states that arrived this
    cycle (:func:`arrival_ages`). A cycle's delay is the oldest of them, rounded up to whole
    control periods ``period`` (s; 0: not rounded), at most ``DELAY_MAX_S``."""
    kept = tuple((s, d) for s, d in history if s > t - DELAY_WINDOW_S)
    if ages:
        oldest = max(ages)
        if period > 0.0:  # whole periods, so that observers agree on it
            oldest = math.ceil(oldest / period - STAMP_EPS / period) * period
        kept += ((t, min(oldest, DELAY_MAX_S)),)
    return (max(d for _, d in kept) if kept else None), kept


def arrival_ages(
    t: float,
    others: tuple[RobotState, ...],
    arrived: tuple[RobotState, ...],
    received: dict[str, tuple[RobotState, ...]],
) -> list[float]:
    """Ages (s) at time ``t`` of the states that arrived since the last cycle: ``arrived``, and
    every latest state among ``others`` newer than the last one ``received`` of its robot (for a
    source that gives only the latest). Stale states and ones from the future do not count."""
    ages = [t - st.stamp for st in arrived if not st.stale]
    for o in others:
        kept = received.get(o.robot_id)
        if not o.stale and (not kept or o.stamp > kept[-1].stamp + STAMP_EPS):
            ages.append(t - o.stamp)
    return [a for a in ages if a >= 0.0]


def common_stamp(t: float, delay: float | None, previous: float | None) -> float | None:
    """The common stamp ``t − delay`` (s), never earlier than the ``previous`` one; None while
    nothing was received."""
    if delay is None:
        return previous
    stamp = t - delay
    return stamp if previous is None else max(stamp, previous)


def interpolate(a: RobotState, b: RobotState, stamp: float) -> RobotState:
    """The state between ``a`` and ``b`` (``a.stamp`` < ``stamp`` < ``b.stamp``), linear in
    position, heading (the short way round) and twist; footprint and limits are ``b``'s."""
    f = (stamp - a.stamp) / (b.stamp - a.stamp)
    pa, pb = a.pose, b.pose
    pose = Pose(
        pa.x + f * (pb.x - pa.x),
        pa.y + f * (pb.y - pa.y),
        wrap_angle(pa.theta + f * wrap_angle(pb.theta - pa.theta)),
    )
    ta, tb = a.twist, b.twist
    twist = Twist(
        ta.vx + f * (tb.vx - ta.vx), ta.vy + f * (tb.vy - ta.vy), ta.omega + f * (tb.omega - ta.omega)
    )
    return RobotState(b.robot_id, pose, twist, b.footprint, b.max_speed, stamp, b.stale)


def state_at(received: tuple[RobotState, ...], stamp: float) -> RobotState:
    """A robot's state at ``stamp`` from the states ``received`` of it (oldest first, non-empty;
    the last is the latest): the one of that stamp, else interpolated between the two around it,
    else the latest (stale, older than ``stamp``, or nothing received before it)."""
    latest = received[-1]
    if latest.stale or latest.stamp <= stamp + STAMP_EPS:
        return latest
    before = None
    for k in range(len(received) - 1, -1, -1):
        if received[k].stamp <= stamp + STAMP_EPS:
            before = k
            break
    if before is None:
        return latest
    a = received[before]
    if abs(a.stamp - stamp) <= STAMP_EPS:
        return a
    return interpolate(a, received[before + 1], stamp)


def remember(
    received: dict[str, tuple[RobotState, ...]],
    others: tuple[RobotState, ...],
    arrived: tuple[RobotState, ...],
    stamp: float,
) -> dict[str, tuple[RobotState, ...]]:
    """The states received of each robot, oldest first: ``received`` with every state that
    ``arrived`` this cycle (in any order: a late one goes where its stamp puts it) and the latest
    ``others``; a stale latest replaces them all. Trimmed to those since ``stamp − KEEP_S``,
    always keeping the last one at or before ``stamp`` and the latest. Robots not among ``others``
    are forgotten."""
    by_id: dict[str, list[RobotState]] = {}
    for st in arrived:
        by_id.setdefault(st.robot_id, []).append(st)
    out: dict[str, tuple[RobotState, ...]] = {}
    for o in others:
        if o.stale:
            out[o.robot_id] = (o,)
            continue
        kept = list(received.get(o.robot_id, ()))
        for st in (*by_id.get(o.robot_id, ()), o):
            if st.stale:
                continue
            k = len(kept)
            while k > 0 and kept[k - 1].stamp > st.stamp + STAMP_EPS:
                k -= 1
            if k > 0 and abs(kept[k - 1].stamp - st.stamp) <= STAMP_EPS:
                continue  # already have it
            kept.insert(k, st)
        first = 0
        for k, st in enumerate(kept):
            if st.stamp <= stamp + STAMP_EPS:
                first = k
        while first > 0 and kept[first - 1].stamp >= stamp - KEEP_S:
            first -= 1
        out[o.robot_id] = tuple(kept[first:])
    return out
