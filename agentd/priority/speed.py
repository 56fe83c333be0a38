"""Speed policies: how a robot's turn σ in a conflict becomes its kinodynamic speed limit.

Each policy is a pure function ``(conflict, fleet, me, headway_s) -> cap`` (m/s) registered by
name; the robot config's ``priority.speed_policy`` (or ``agentd run --speed-policy``) selects one.
A policy may also take the keywords ``headway_from``, ``gate_release`` and ``approach_gain`` (the
config's ``priority`` keys of those names); one registered without them is called without them.

* ``inverse-sigma`` — the paper: V_max(σ) = V_MAX/σ, V_MAX the max speed gossiped by the robot
  with σ = 1.
* ``headway`` — ours: a reservation schedule at the conflict point. Robot q may reach the conflict
  point no earlier than its predecessor's scheduled time plus a time headway,

      t_1 = s_1 / V_1,   t_q = max(s_q / V_q, t_{q−1} + h_q),
      h_q = headway_s + (L_{q−1} + L_q) / (2 V_{q−1}),

  (s progress to the conflict point, V gossiped max speed, L footprint length), and drives no faster
  than s_q / t_q to meet that time: it arrives on time at constant speed. With the robot config's
  ``priority.approach_gain`` k > 0, it drives no faster than V_q − k·(V_q·t_q − s_q) instead:
  V_q·t_q − s_q is how much too close it is to arrive at full speed on time, and that shortfall
  decays at the rate k. So it holds back early, while it is far, and reaches the point at full
  speed on time, instead of crawling up to it. ``snupi_priority`` passes the gain (the F1/10's:
  4 s⁻¹) only while the robot follows a searched path through a tight gap, with the headway
  ``priority.path_headway_s`` there (the F1/10's: 0.2 s) instead of ``headway_s``. Lab doorway,
  3 cars, 25 trials at each of seeds 1–5: mean flow 3.14 (m·s)⁻¹ instead of 2.82, 125
  successes instead of 124; at seed 1, 48 of the 50 following cars cross at 1.49 m/s or more
  (2 of 50 before). With the 0.2 s headway on the arcs too, the mixed doorway 6 lost a second
  trial (``benchmarks/results/eval-2d95c23/``, ``benchmarks/results/variants-214bd58/``).
  The first robot is never slowed, robots far behind are slowed only as much as needed, and the
  spacing at the bottleneck is about one body length plus ``headway_s`` of travel: close to the
  physical flow limit, without the V_MAX/σ crawl of late turns.
  A robot past the conflict point is never capped. A predecessor past the point (s < 0) counts
  as at the point now (t = 0; ``headway_from`` "now", the default), or, with the robot config's
  ``priority.headway_from: pass`` (the F1/10's), as having reached it −s/V ago, so that the
  headway runs from when it passed. With "now", a follower is held to s/h once its predecessor is
  through and slows down as it nears the point, although the predecessor is already h or more
  ahead: lab doorway, 3 cars, seed 1, trial 18, r1's cap fell from 1.42 to 0.77 m/s between
  1.6 and 2.0 s, after the car ahead had crossed at 1.35 s, until that car left the conflict set.
  With "pass", 25 trials at each of seeds 1–5: flow 1.65 instead of 1.44 (m·s)⁻¹ on average,
  124 successes instead of 122 (``benchmarks/results/variants-1502013/``).
* ``gated-headway`` — ``headway`` plus a stop line: a robot whose turn has not come stays out of
  the zone, braking (at ``GATE_DECEL``) to stop ``GATE_MARGIN`` short of its edge, until the robot
  ahead of it in σ lets it in: a robot going the same way once it is a body length plus
  ``GATE_GAP`` ahead, a crossing one once it has passed the conflict point, an oncoming one once it
  has left the conflict set. The queue waits outside the zone, where it does not block the way in.
  A robot ahead in σ that comes toward it through the zone closes the one lane, whoever the
  predecessor is, and stops a robot already inside (robots committed from both ends at once); one
  waiting for such a robot stands aside out of its way (``agentd.priority.aside``).
  With the robot config's ``priority.gate_release: predicted`` (the F1/10's), a robot is also
  let in once the one ahead, inside the zone and moving at ``RELEASE_SPEED`` or more, will reach
  the conflict point at its observed speed before this one could at full speed: it need not wait
  for the point to be passed. A car held at the stop line stops at the angle it came at and
  starts again from rest; let in early it keeps rolling. ``snupi_priority`` passes "predicted"
  only while the robot follows a searched path (a car near a tight gap); on the arcs it is
  "passed". Mixed fleet, 3 robots, trial 5, with "predicted" on the arcs too: in the 1 m doorway
  the car went in at full speed behind the Jackal, met the wall beside the door at 17° and backed
  and filled until the time limit. Behind a car it follows, a car keeps off where that car would
  stop (``agentd.agent``), so it can roll up behind it through the gap. Lab doorway, 3 cars, 25
  trials at each of seeds 1–5: mean flow 2.82 (m·s)⁻¹ with both, 2.44 with "predicted" alone,
  2.18 with neither (``benchmarks/results/eval-651b432/``).
* ``by-zone-kind`` — the default: each zone by its kind (``ZONE_KIND_POLICY``). ``gated-headway``
  in a passage (a door, a corridor), where the flows queue for one gap and a robot let in early
  only blocks the way; ``inverse-sigma`` at a junction, where crossing flows slow down early and
  weave through each other instead of stopping at a line.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from typing import Protocol

from agentd.priority.aside import oncoming_ahead
from agentd.priority.conflict import Fleet
from agentd.priority.sigma import Conflict
from agentd.world.zones import JUNCTION, PASSAGE


class SpeedPolicy(Protocol):
    """``(conflict, fleet, me, headway_s, *, headway_from, gate_release, approach_gain) -> cap``
    (m/s): the speed cap of fleet index ``me``; ``headway_s`` and the keywords as in the robot
    config's ``priority``."""

    def __call__(
        self,
        conflict: Conflict,
        fleet: Fleet,
        me: int,
        headway_s: float,
        *,
        headway_from: str = "now",
        gate_release: str = "passed",
        approach_gain: float = 0.0,
    ) -> float: ...


#: The keyword options a policy may take (the robot config's ``priority`` keys of those names).
POLICY_OPTIONS = ("headway_from", "gate_release", "approach_gain")


GATE_DECEL = 1.0  # m/s², gentle enough for every bundled robot kind
GATE_MARGIN = 0.15  # m short of the zone edge
GATE_MARGIN_ONCOMING = 1.0  # m: wait farther back for an oncoming robot, leaving it room to come out
GATE_GAP = 1.0  # m between a follower and the robot ahead of it, beyond their half lengths
#: ``gate_release`` "predicted": a predecessor inside the zone moving at least this fast (m/s) ...
RELEASE_SPEED = 0.3
FOLLOW_COS = math.cos(math.radians(45.0))
QUEUE_GAP = 0.4  # m between queue slots beyond a body length
QUEUE_DEPTH = 0.0  # m: the deepest queue slot (0: every waiting robot holds at the stop line)

SPEED_POLICIES: dict[str, SpeedPolicy] = {}


def speed_policy(name: str) -> Callable[[Callable[..., float]], Callable[..., float]]:
    """Register a policy under ``name``. One that does not take every keyword of
    ``POLICY_OPTIONS`` (the plain ``(conflict, fleet, me, headway_s)`` form, say) is registered
    behind an adapter that passes it only those it takes."""

    def register(fn: Callable[..., float]) -> Callable[..., float]:
        params = inspect.signature(fn).parameters
        if any(p.kind is p.VAR_KEYWORD for p in params.values()):
            takes = set(POLICY_OPTIONS)
        else:
            takes = {k for k in POLICY_OPTIONS if k in params}
        if takes == set(POLICY_OPTIONS):
            SPEED_POLICIES[name] = fn
        else:

            def adapted(
                conflict: Conflict, fleet: Fleet, me: int, headway_s: float, **options: str | float
            ) -> float:
                return fn(conflict, fleet, me, headway_s, **{k: v for k, v in options.items() if k in takes})

            SPEED_POLICIES[name] = adapted
        return fn

    return register


#: What ``by-zone-kind`` does in each kind of zone; ``gated-headway`` in a zone of any other kind.
ZONE_KIND_POLICY: dict[str, str] = {PASSAGE: "gated-headway", JUNCTION: "inverse-sigma"}


def get_speed_policy(name: str) -> SpeedPolicy:
    try:
        return SPEED_POLICIES[name]
    except KeyError:
        raise ValueError(
            f"unknown speed policy {name!r}; known: {', '.join(sorted(SPEED_POLICIES))}"
        ) from None


@speed_policy("inverse-sigma")
def inverse_sigma(
    conflict: Conflict, fleet: Fleet, me: int, headway_s: float, **_options: str | float
) -> float:
    """V_MAX/σ (the paper)."""
    sigma = conflict.order.index(me) + 1
    v_max = float(fleet.max_speed[conflict.order[0]])
    return v_max / sigma


@speed_policy("headway")
def headway(
    conflict: Conflict,
    fleet: Fleet,
    me: int,
    headway_s: float,
    *,
    headway_from: str = "now",
    approach_gain: float = 0.0,
    **_options: str | float,
) -> float:
    """Time-headway reservation at the conflict point (see module docs): the cap (m/s) that keeps
    robot ``me`` from reaching the point before its scheduled time t_q (s); inf when nothing does.
    ``approach_gain`` (1/s): 0 arrives at t_q at constant speed, s_q/t_q; k > 0 caps at
    V_q − k·(V_q·t_q − s_q) (never below 0), to arrive at t_q at full speed."""
    s = conflict.progress
    t_prev = -math.inf
    prev = -1
    for i in conflict.order:
        v = max(float(fleet.max_speed[i]), 1e-3)
        # a predecessor past the point (s < 0): at the point now, or there −s/V ago ("pass")
        own = (float(s[i]) if headway_from == "pass" and i != me else max(float(s[i]), 0.0)) / v
        if prev < 0:
            t = own
        else:
            h = headway_s + 0.5 * (fleet.length[prev] + fleet.length[i]) / max(
                float(fleet.max_speed[prev]), 1e-3
            )
            t = max(own, t_prev + h)
        if i == me:
            if s[i] <= 0.0 or t <= 0.0:
                return math.inf
            if approach_gain <= 0.0:
                return float(s[i]) / t
            short = v * t - float(s[i])  # m too close to reach the point at full speed on time
            return math.inf if short <= 0.0 else max(v - approach_gain * short, 0.0)
        t_prev, prev = t, i
    return math.inf


@speed_policy("gated-headway")
def gated_headway(
    conflict: Conflict,
    fleet: Fleet,
    me: int,
    headway_s: float,
    *,
    headway_from: str = "now",
    gate_release: str = "passed",
    approach_gain: float = 0.0,
) -> float:
    """``headway``, and wait outside the zone until the predecessor lets this robot in
    (:func:`_gate_open`; see the module docs)."""
    cap = headway(conflict, fleet, me, headway_s, headway_from=headway_from, approach_gain=approach_gain)
    q = conflict.order.index(me)
    if q == 0 or conflict.distance is None:
        return cap
    pred = conflict.order[q - 1]
    d = float(conflict.distance[me])
    # a robot ahead in σ coming the other way closes the one lane to me, not just my predecessor
    # (robots committed at once from both ends, or a predecessor following that robot)
    against = oncoming_ahead(conflict, fleet, me, float(fleet.heading[me]))
    if d <= 0.0:
        return 0.0 if against else cap  # already inside: committed, unless it would meet one head-on
    if not against and _gate_open(conflict, fleet, pred, me, gate_release):
        return cap
    oncoming = against or math.cos(float(fleet.heading[pred]) - float(fleet.heading[me])) < -FOLLOW_COS
    margin = GATE_MARGIN_ONCOMING if oncoming else GATE_MARGIN
    margin += min(_queue_slot(conflict, fleet, q) * (float(fleet.length[me]) + QUEUE_GAP), QUEUE_DEPTH)
    return min(cap, math.sqrt(2.0 * GATE_DECEL * max(d - margin, 0.0)))


def _queue_slot(conflict: Conflict, fleet: Fleet, q: int) -> int:
    """How many robots ahead of turn ``q`` wait outside the zone too (not yet let in: outside it and
    not past the conflict point): the queue slot, counted back
    from the stop line, where turn ``q`` holds so that the waiting robots do not crowd the way in."""
    d = conflict.distance
    s = conflict.progress
    waiting = sum(1 for i in conflict.order[:q] if d is not None and d[i] > 0.0 and s[i] > 0.0)
    return waiting


def _gate_open(conflict: Conflict, fleet: Fleet, pred: int, me: int, release: str = "passed") -> bool:
    """May ``me`` enter the zone behind ``pred``? It depends on how their headings meet:

    * head-on (|Δθ| > 135°): not while ``pred`` is still in the conflict set (it would drive into us);
    * crossing: once ``pred`` has passed the conflict point;
    * following (|Δθ| < 45°): once ``pred`` is a body length plus ``GATE_GAP`` closer to the point;
    * with ``release`` "predicted" (``priority.gate_release``), also once ``pred``, inside the zone
      and moving at ``RELEASE_SPEED`` or more, will reach the point at its observed speed before
      ``me`` could at its full speed (see the module docs).
    """
    s = conflict.progress
    cos_dth = math.cos(float(fleet.heading[pred]) - float(fleet.heading[me]))
    if cos_dth < -FOLLOW_COS:
        return False
    if s[pred] <= 0.0:
        return True
    if release == "predicted" and conflict.distance is not None and conflict.distance[pred] <= 0.0:
        v_pred = float(fleet.speed[pred])
        if v_pred >= RELEASE_SPEED and float(s[pred]) / v_pred <= float(s[me]) / max(
            float(fleet.max_speed[me]), 1e-3
        ):
            return True
    if cos_dth > FOLLOW_COS:
        gap = 0.5 * (float(fleet.length[pred]) + float(fleet.length[me])) + GATE_GAP
        return float(s[me] - s[pred]) >= gap
    return False


def zone_policy(name: str, kind: str) -> str:
    """The policy that speed policy ``name`` applies in a zone of ``kind``."""
    if name == "by-zone-kind":
        return ZONE_KIND_POLICY.get(kind, "gated-headway")
    return name


@speed_policy("by-zone-kind")
def by_zone_kind(
    conflict: Conflict, fleet: Fleet, me: int, headway_s: float, **options: str | float
) -> float:
    """The policy ``ZONE_KIND_POLICY`` names for this conflict's zone kind (given the options)."""
    policy = SPEED_POLICIES[zone_policy("by-zone-kind", conflict.kind)]
    return policy(conflict, fleet, me, headway_s, **options)
