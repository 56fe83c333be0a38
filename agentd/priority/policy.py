"""The top level of the bi-level planner: conflict sets, decentralized σ and the speed cap.

``snupi_priority(observation, memory)`` is the priority policy of the planner named ``snupi``
(registered in ``agentd.agent``): for every conflict zone near the robot it finds the conflict
set from observed poses and headings, computes σ with the auction on public valuations, and turns
the robot's own turn into a speed cap with the configured speed policy. It returns the cap (m/s,
``inf`` when the robot is in no conflict with others) and its memory, which also carries the σ
views that the simulator records for ``sigma_agreement``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from agentd.core.geometry import boxes_near
from agentd.core.types import RobotState
from agentd.planner.carrot import segment_clear
from agentd.priority.align import arrival_ages, common_stamp, reference_delay, remember, state_at
from agentd.priority.aside import (
    HOLD_CLEAR,
    HOLD_REACH,
    HOLD_SPEED,
    HOLD_TOL,
    REJOIN_S,
    Hold,
    about_out,
    choose_spot,
    entry_of,
    oncoming,
    ready_spot,
    spots,
    still_to_come,
    taken,
)
from agentd.priority.conflict import EXIT_DIST, MAX_PREDICT_S, Fleet, Track, smooth
from agentd.priority.sigma import Conflict, conflict_order
from agentd.priority.speed import POLICY_OPTIONS, get_speed_policy, zone_policy

if TYPE_CHECKING:
    from agentd.agent import Memory, Observation


TRACK_MARGIN = 6.0  # m of plan beyond detect_dist along which a robot follows zones' conflict sets


@dataclass(frozen=True)
class PriorityMemory:
    """``last_own``: the robot's state as it published it last cycle (what the others see);
    ``sigma_views``: zone → member ids in turn order, for zones this robot is a member of;
    ``sigma``: zone → this robot's turn (1-based); ``cap``: the last speed cap (m/s);
    ``committed``: zone → the committed robots in turn order (they keep their turns);
    ``members``: zone → last cycle's conflict set (membership hysteresis), for every zone tracked;
    ``tied``: zone → last cycle's tie groups (robots whose bids count as equal, with hysteresis);
    ``tracks``: robot id → its filtered pose (see ``agentd.priority.conflict.smooth``);
    ``published``: the robot's own states as it published them over the last ``MAX_PREDICT_S``
    (see :func:`_own_as_seen`); ``hold``: where it stands aside for an oncoming flow, if it does
    (see ``agentd.priority.aside``); ``rejoin``: the point (x, y m) on the lane it heads for
    after standing aside, and until when (s); ``slow_until``: until when (s) it keeps to the
    stand-aside speed after that (see :func:`_rejoin`); ``received``: robot id → the states
    received of it lately, oldest first; ``delays``: (time, delay) of the messages that arrived
    over the last second, and ``common``: the common stamp of last cycle (see
    ``agentd.priority.align``)."""

    last_own: RobotState | None = None
    published: tuple[RobotState, ...] = ()  # own states as published (stamped), oldest first
    sigma_views: dict[str, tuple[str, ...]] = field(default_factory=dict)
    sigma: dict[str, int] = field(default_factory=dict)
    cap: float = math.inf
    committed: dict[str, tuple[str, ...]] = field(default_factory=dict)
    members: dict[str, frozenset[str]] = field(default_factory=dict)
    tied: dict[str, frozenset[frozenset[str]]] = field(default_factory=dict)
    tracks: dict[str, Track] = field(default_factory=dict)
    hold: Hold | None = None
    rejoin: tuple[float, float, float] | None = None
    slow_until: float = -math.inf
    received: dict[str, tuple[RobotState, ...]] = field(default_factory=dict)
    delays: tuple[tuple[float, float], ...] = ()
    common: float | None = None


def _path_ahead(obs: Observation, memory: Memory, length: float, step: float = 0.5) -> np.ndarray:
    """Points (k, 2) every ``step`` m along the robot's global plan, from where it is, for
    ``length`` m (just its position when it has no plan)."""
    here = np.array([[obs.own.pose.x, obs.own.pose.y]])
    plan = memory.plan
    if plan is None or len(plan) < 2:
        return here
    verts = np.vstack((here, plan[min(memory.progress + 1, len(plan) - 1) :]))
    seg = np.diff(verts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate(([0.0], np.cumsum(seg_len)))
    s = np.arange(0.0, min(length, float(cum[-1])) + 1e-9, step)
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    f = np.where(seg_len[k] > 0, (s - cum[k]) / np.maximum(seg_len[k], 1e-12), 0.0)
    return verts[k] + f[:, None] * seg[k]


def _zones_on_path(obs: Observation, memory: Memory, length: float, near: float) -> list[int]:
    """Indices into ``obs.world.zones`` of the zones within ``near`` m of the next ``length`` m of
    the robot's plan: the conflicts it is heading into (DESIGN.md §1.2: zones on or near the plan)."""
    if not obs.world.zones:
        return []
    return np.flatnonzero(boxes_near(obs.world.zone_boxes, _path_ahead(obs, memory, length), near)).tolist()


def _zones_with_robots(boxes: np.ndarray, fleet: Fleet, reach: float) -> np.ndarray:
    """(Z,) bool: the zones (by their boxes (Z, 4)) with at least one robot within ``reach`` of
    their bounding box (vectorized pre-filter: a zone nobody is near has an empty conflict set)."""
    return boxes_near(boxes, fleet.xy, reach)


def _own_as_seen(published: tuple[RobotState, ...], stamp: float | None) -> RobotState:
    """This robot's state as the others see it now: its published state at the common ``stamp``
    (``agentd.priority.align``: as old as the states it receives of them, the network latency plus
    up to a cycle), at least the last one published (None: nothing received yet).

    Every member judges everyone's state as received, brought to a common reference time; judging
    its own fresher than the others can see it, a robot would leave or commit to a zone, or pass a
    robot in valuation, a latency before they notice. Under the default sensing (one cycle late)
    this is the state published last cycle."""
    if stamp is None:
        return published[-1]
    return state_at(published, stamp)


def snupi_priority(obs: Observation, memory: Memory) -> tuple[float, PriorityMemory]:
    """Speed cap from this robot's σ in every conflict it is part of (see module docs)."""
    prev = memory.priority if isinstance(memory.priority, PriorityMemory) else PriorityMemory()
    pcfg = obs.spec.config.priority
    # this robot's state as it published it last cycle, stamped then; before its first
    # publication, its state now (what the others will first receive, stamped now)
    if prev.last_own is not None:
        own_last = replace(prev.last_own, stamp=obs.t - obs.dt)
    else:
        own_last = replace(obs.own, stamp=obs.t)
    published = (*(p for p in prev.published if p.stamp > own_last.stamp - MAX_PREDICT_S), own_last)
    # everyone's state at one common stamp, as old as the states received (agentd.priority.align)
    # the delays messages arrived with, and at least the age of the freshest state held (before
    # anything newer than the first state arrives, the common stamp is that state's)
    ages = [a for a in arrival_ages(obs.t, obs.others, obs.arrived, prev.received) if a <= MAX_PREDICT_S]
    fresh = [obs.t - o.stamp for o in obs.others if not o.stale and 0.0 <= obs.t - o.stamp <= MAX_PREDICT_S]
    delay, delays = reference_delay(prev.delays, obs.t, ages + ([min(fresh)] if fresh else []), obs.dt)
    common = common_stamp(obs.t, delay, prev.common)
    received = remember(prev.received, obs.others, obs.arrived, obs.t if common is None else common)
    own_pub = _own_as_seen(published, common)
    others = [o if common is None else state_at(received[o.robot_id], common) for o in obs.others]
    tracks, states = smooth(prev.tracks, [own_pub, *others], own=own_pub.robot_id)
    # zones on the path ahead, tracked from well before joining them so that the committed order
    # is known on arrival; and every zone this robot is near, since the others judge it by its pose.
    # "Near" reaches as far as the path ahead does: a robot that has passed a zone and turns about
    # near its goal, a few metres on, faces the zone again and rejoins its conflict; had it stopped
    # following the zone, it would rank the committed robots afresh and could disagree with those
    # that saw them commit (intersection 10, inverse-sigma: four trials, agreement down to 0.92)
    world = obs.world
    reach = pcfg.detect_dist + TRACK_MARGIN
    zones = _zones_on_path(obs, memory, reach, 1.0)
    own_xy = np.array([(own_pub.pose.x, own_pub.pose.y)], dtype=float)
    near_me = np.flatnonzero(boxes_near(world.zone_boxes, own_xy, reach))
    tracked = {world.zone_first[i] for i in zones}
    zones += [int(i) for i in near_me if world.zone_first[i] not in tracked]
    # what is kept whatever the zones: the published states, the tracks and the common stamp
    kept = PriorityMemory(
        last_own=obs.own, tracks=tracks, published=published, received=received, delays=delays, common=common
    )
    if not zones:
        return math.inf, kept
    # everyone's state at one reference time, one control period ago: the age of this robot's
    # published state, so that under the nominal one-cycle network latency nothing is extrapolated
    t_ref = obs.t - obs.dt
    fleet = Fleet.at(states, t_ref, accel=[tracks[st.robot_id].ax for st in states])
    policy = get_speed_policy(pcfg.speed_policy)
    options = {k: getattr(pcfg, k) for k in POLICY_OPTIONS}  # the config's priority keys of those names
    # a car lining up for a tight gap on a searched path (see agentd.priority.speed) is let in early,
    # held back to cross at full speed, and keeps its own headway; on the arcs it does none of these
    headway_s = pcfg.headway_s
    if memory.car.path is None:
        options["gate_release"] = "passed"
        options["approach_gain"] = 0.0
    elif pcfg.path_headway_s is not None:
        headway_s = pcfg.path_headway_s
    tol = math.radians(pcfg.heading_tol_deg)
    caps: dict[str, float] = {}
    found: dict[str, tuple[object, Conflict]] = {}
    views: dict[str, tuple[str, ...]] = {}
    sigma: dict[str, int] = {}
    committed: dict[str, tuple[str, ...]] = {}
    members: dict[str, frozenset[str]] = {}
    tied: dict[str, frozenset[frozenset[str]]] = {}
    crowded = _zones_with_robots(world.zone_boxes[zones], fleet, pcfg.detect_dist + EXIT_DIST)
    for z in (world.zones[i] for i, ok in zip(zones, crowded, strict=True) if ok):
        conflict = conflict_order(
            z,
            fleet,
            pcfg.detect_dist,
            tol,
            prev.committed.get(z.name, ()),
            prev.members.get(z.name, ()),
            prev.tied.get(z.name, frozenset()),
        )
        if conflict is None:
            continue
        found[z.name] = (z, conflict)
        committed[z.name] = tuple(fleet.ids[i] for i in conflict.order if conflict.committed[i])
        members[z.name] = frozenset(fleet.ids[i] for i in conflict.order)
        if conflict.tied:
            tied[z.name] = conflict.tied
        if 0 not in conflict.order:
            continue
        views[z.name] = tuple(fleet.ids[i] for i in conflict.order)
        sigma[z.name] = conflict.order.index(0) + 1
        if len(conflict.order) >= 2:
            caps[z.name] = policy(conflict, fleet, 0, headway_s, **options)
    hold, rejoin, slow_until = None, None, -math.inf
    if memory.plan is not None and not memory.arrived:
        hold = _stand_aside(obs, memory, prev.hold, fleet, found, pcfg.speed_policy, reach)
        rejoin, slow_until = _rejoin(obs, prev, hold)
    if hold is not None:
        caps[hold.zone] = HOLD_SPEED  # moving aside (or waiting there) instead of to the stop line
    cap = min(caps.values(), default=math.inf)
    if obs.t < slow_until:  # slowly back to the lane, to turn into it there (it is one lane wide)
        cap = min(cap, HOLD_SPEED)
    return cap, replace(
        kept,
        sigma_views=views,
        sigma=sigma,
        cap=cap,
        committed=committed,
        members=members,
        tied=tied,
        hold=hold,
        rejoin=rejoin,
        slow_until=slow_until,
    )


def _rejoin(
    obs: Observation, prev: PriorityMemory, hold: Hold | None
) -> tuple[tuple[float, float, float] | None, float]:
    """The lane point this robot heads for now that its wait beside a mouth has ended, if any (set
    when the wait ends, kept for ``REJOIN_S`` until the robot is there or another robot is), and
    until when (s) it keeps to ``HOLD_SPEED``: the leg's end, even once it no longer heads for the
    point because another robot stands there. From beside the mouth straight at it, at full speed,
    a robot swung into the one-lane corridor 25° off its axis and touched the wall at 0.7 m/s
    (hallway 5, trial 4). Once there, it goes on at full speed."""
    if hold is None and prev.hold is not None:
        x, y = prev.hold.lane
        return (x, y, obs.t + REJOIN_S), obs.t + REJOIN_S
    if prev.rejoin is None:
        return None, prev.slow_until
    x, y, until = prev.rejoin
    own = obs.own.pose
    if math.hypot(x - own.x, y - own.y) <= HOLD_TOL:
        return None, -math.inf
    others = np.array([(o.pose.x, o.pose.y) for o in obs.others], dtype=float).reshape(-1, 2)
    if hold is not None or obs.t >= until or taken(np.array([x, y]), others):
        return None, until
    return prev.rejoin, until


def _stand_aside(
    obs: Observation,
    memory: Memory,
    prev: Hold | None,
    fleet: Fleet,
    found: dict[str, tuple[object, Conflict]],
    policy_name: str,
    reach: float,
) -> Hold | None:
    """Where this robot (fleet index 0) stands aside for an oncoming flow, or None.

    It keeps standing aside (at the same spot, unless another robot took it) while a robot of the
    zone's conflict set still comes toward it through the zone, and starts to when, at most
    ``HOLD_REACH`` from a gated passage, it waits its turn behind such a robot. A robot that cannot
    turn in place (a car) cannot reach a spot beside the mouth and keeps to the stop line."""
    if not obs.spec.can_turn_in_place:
        return None
    here = np.array([obs.own.pose.x, obs.own.pose.y])
    others = np.array([(o.pose.x, o.pose.y) for o in obs.others], dtype=float).reshape(-1, 2)
    hw = obs.spec.footprint.half_width
    side = hw + max((o.footprint.half_width for o in obs.others), default=hw) + HOLD_CLEAR
    room = obs.spec.footprint.radius + obs.spec.config.planner.obstacle_margin
    cloud = obs.world.cloud

    def free(entry: np.ndarray) -> Callable[[np.ndarray], bool]:
        # room for the robot at the spot, and a way there from the mouth on this side of the walls
        def ok(p: np.ndarray) -> bool:
            if len(cloud.near(float(p[0]), float(p[1]), room)) > 0:
                return False
            mid, half = 0.5 * (entry + p), 0.5 * float(np.hypot(*(p - entry)))
            return segment_clear(entry, p, cloud.near(float(mid[0]), float(mid[1]), half + hw), hw)

        return ok

    if prev is not None:
        zone_conflict = found.get(prev.zone)
        if zone_conflict is None:
            return None
        coming = oncoming(zone_conflict[1], fleet, 0, prev.inward)
        if not coming:
            return None
        entry = np.array(prev.entry)
        last_out = len(coming) == 1 and about_out(prev, fleet.xy[coming[0]])
        if not prev.ready and prev.reached(here) and last_out:
            step_up = ready_spot(prev, room)
            if not taken(step_up, others) and free(entry)(step_up):
                return prev.moved_to(step_up, ready=True)
        if taken(np.array(prev.spot), others):
            new = choose_spot(spots(entry, prev.inward, side), here, others, free(entry))
            if new is None:
                return prev
            return prev.moved_to(new, ready=False)
        return prev
    way = _path_ahead(obs, memory, reach)
    for name, (zone, conflict) in found.items():
        if zone_policy(policy_name, conflict.kind) != "gated-headway":
            continue
        if 0 not in conflict.order or conflict.order[0] == 0 or conflict.distance is None:
            continue
        if float(conflict.distance[0]) > HOLD_REACH:
            continue
        entry = entry_of(zone, way, here, obs.own.pose.theta)
        if entry is None:
            continue
        point, inward = entry
        if not any(still_to_come(point, inward, fleet.xy[j]) for j in oncoming(conflict, fleet, 0, inward)):
            continue
        spot = choose_spot(spots(point, inward, side), here, others, free(point))
        if spot is None:
            continue
        return Hold.at(name, point, inward, spot)
    return None
