"""Recovery manoeuvres of the local planner: what a robot does when driving its best arc will not do.

``agentd.agent.decide`` drives the best-scoring free arc. These are the exceptions, tried in this
order within one cycle, each a small function that either takes over the cycle (returns the
command and memory) or lets ``decide`` go on:

1. :func:`make_way` — held for its turn in the lane of a robot whose turn comes first and that comes
   toward it: back off straight, out of its way.
2. :func:`turn_in_place` — the carrot is outside the field of view: brake, then turn in place
   toward it (or first move off to where the turn is free).
3. :func:`detour` — stuck facing an obstacle (no arc can be driven, standing still): for
   ``DETOUR_S`` take only arcs that lead clear of it, turning in place first to a heading that has
   one if need be.
4. :func:`end_back_off_early` — the way ahead cleared while backing off: go on.
5. :func:`back_off` — pinned: turn toward the carrot if that is free, else move off to where it is,
   else back off (a car: a three-point turn).

The state lives in :class:`agentd.agent.Memory` (``turning``, ``detour_until``, ``detour_heading``,
``backup_until``). Obstacle points are in the robot's body frame (x forward, y left, m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from agentd.core.geometry import relative, wrap_angle
from agentd.core.types import Command, Limits, Pose
from agentd.planner.arcs import Body, free_path_lengths, rollout

if TYPE_CHECKING:
    from agentd.agent import Memory, Observation, RobotSpec
    from agentd.planner.arcs import Rollouts
    from agentd.planner.critics import Scored

Step = tuple[Command, "Memory"]

BACKUP_S = 0.8  # s a pinned robot backs off for
DETOUR_S = 3.0  # s a stuck robot keeps to the arcs that lead clear of the obstacle
DETOUR_MIN_LEN = 0.6  # m: the free length of an arc that counts as a way round
BACKUP_SPEED = 0.25  # m/s
REVERSE_CHECK = 0.3  # m of a car's curved back-off that must be free
MAKE_WAY_DIST = 2.5  # m: a waiting robot this far ahead of an oncoming robot with the right of way backs off
MAKE_WAY_SPEED = 0.3  # m/s: ... if that robot moves at least this fast
MAKE_WAY_NEAR = 1.5  # m: ... or this far ahead of one that stands, facing it
PIN_WAIT_S = 1.0  # s a robot stands pinned with no recovery before its last resort (see back_off)
#: Turns in place (rad) a stuck robot considers for a detour, nearest first.
ESCAPE_TURNS = tuple(math.radians(a) for a in (30.0, 55.0, 80.0))


@dataclass(frozen=True, slots=True)
class Near:
    """The obstacles around the robot this cycle (body frame, m): ``pts`` walls and robots as they
    are (robots inflated), ``pred`` robots where they are predicted to be, ``both`` the two
    together (what a back-off must not hit)."""

    pts: np.ndarray
    pred: np.ndarray
    both: np.ndarray

    @classmethod
    def of(cls, pts: np.ndarray, pred: np.ndarray) -> Near:
        return cls(pts, pred, np.concatenate((pts, pred)) if pred.size else pts)


# ----------------------------------------------------------------------------- commands


def brake(v: float, spec: RobotSpec, dt: float) -> float:
    """The forward speed (m/s) after one period ``dt`` (s) of braking at the deceleration limit."""
    return max(0.0, v - spec.limits.max_decel * dt)


def rotate_command(obs: Observation, heading_error: float) -> Command:
    """Turn in place: 1-D time-optimal control of the heading error (rad) under ω and α limits."""
    lim = obs.spec.limits
    w_now = obs.own.twist.omega
    w_des = math.copysign(
        min(lim.max_omega, math.sqrt(2.0 * lim.max_alpha * abs(heading_error))), heading_error
    )
    dw = lim.max_alpha * obs.dt
    w = min(max(w_des, w_now - dw), w_now + dw)
    return Command(0.0, 0.0, w)


def backup_speed(lim: Limits) -> float:
    """The speed (m/s, positive) of every back-off and move-off manoeuvre."""
    return min(BACKUP_SPEED, lim.max_speed)


# ----------------------------------------------------------------------------- 1. make way


def make_way(obs: Observation, memory: Memory, near: Near, cap: float, v: float) -> Step | None:
    """Held for its turn (speed cap ≤ 0.05 m/s, slower than 0.3 m/s, able to turn in place) right
    in the way of a robot whose turn comes first and that comes toward it (the oncoming batch of a
    head-on zone, leaving the zone where this one waits): back off straight while that lasts and
    the way behind is free (0.15 m), to let it out."""
    spec = obs.spec
    if not (spec.can_turn_in_place and cap <= 0.05 and v <= 0.3 and in_the_way(obs, memory)):
        return None
    if rear_free(near.both, spec, spec.config.planner.obstacle_margin) < 0.15:
        return None
    return Command(-backup_speed(spec.limits), 0.0, 0.0), replace(memory, status="make-way")


def waiting_turn(memory: Memory) -> bool:
    """True when the robot is in a conflict and not first in σ: what blocks it is most likely the
    robot whose turn comes before its own, and it should wait behind it, not drive round it."""
    sigma = getattr(memory.priority, "sigma", None)
    return bool(sigma) and max(sigma.values()) > 1


def turns_around(prio: object, me: str) -> tuple[frozenset[str], frozenset[str]]:
    """The robots before and after ``me`` in the turn order σ of any conflict ``me`` is in (from
    the priority memory's σ views; none for a planner without σ)."""
    views = getattr(prio, "sigma_views", None) or {}
    before: set[str] = set()
    after: set[str] = set()
    for order in views.values():
        if me in order:
            k = order.index(me)
            before.update(order[:k])
            after.update(order[k + 1 :])
    return frozenset(before), frozenset(after)


def in_the_way(obs: Observation, memory: Memory) -> bool:
    """True if a robot ahead of this one in σ (at a zone where this one waits) moves toward it and
    this one stands in its lane: within ``MAKE_WAY_DIST`` ahead of it (``MAKE_WAY_NEAR`` ahead of
    its heading if it stands) and closer to its line of travel than their half widths plus
    margins (map frame)."""
    first, _ = turns_around(memory.priority, obs.own.robot_id)
    if not first:
        return False
    own = obs.own
    lane_pad = 2 * obs.spec.config.planner.obstacle_margin + obs.spec.config.planner.robot_margin
    for o in obs.others:
        if o.robot_id not in first or not (o.pose.is_finite() and o.twist.is_finite()):
            continue
        speed = math.hypot(o.twist.vx, o.twist.vy)
        # its direction of travel in the map frame; one that stands (stuck in front of this one,
        # say) is judged by its heading, nearer
        moving = speed >= MAKE_WAY_SPEED
        heading = o.pose.theta + (math.atan2(o.twist.vy, o.twist.vx) if moving else 0.0)
        reach = MAKE_WAY_DIST if moving else MAKE_WAY_NEAR
        me = relative(Pose(o.pose.x, o.pose.y, heading), own.pose)  # in its frame of travel
        ahead, side = me.x, me.y
        lane = o.footprint.half_width + own.footprint.half_width + lane_pad
        if 0.0 < ahead < reach and abs(side) < lane:
            return True
    return False


# ----------------------------------------------------------------------------- 2. turn in place


def turn_in_place(
    obs: Observation, memory: Memory, near: Near, bearing: float, v: float, fov_deg: float | None = None
) -> tuple[Step | None, Memory]:
    """A robot that can turn in place and whose carrot lies outside its field of view
    (``fov_deg``, by default ``local_fov_deg``; not during a detour) turns toward it until within
    10°: braking first, then turning if the disc it sweeps is free, else moving off to where it is.
    Too close to anything to
    do either, it plans an arc this cycle instead (the back-off handles a pinned robot) and tries
    again next cycle: a robot that waited for ever might be the one the others wait for.

    ``bearing``: the carrot's direction (rad, body frame). Returns the step, or None and the
    memory to go on with."""
    spec = obs.spec
    if not spec.can_turn_in_place:
        return None, memory
    fov = math.radians(spec.config.planner.local_fov_deg if fov_deg is None else fov_deg)
    turning = memory.turning
    if not turning and abs(bearing) > fov and memory.detour_until <= obs.t:
        turning = True
    elif turning and abs(bearing) < math.radians(10.0):
        turning = False
    if not turning:
        return None, (replace(memory, turning=False) if memory.turning else memory)
    if v > 0.1:
        return (
            Command(brake(v, spec, obs.dt), 0.0, 0.0),
            replace(memory, turning=True, status="turn-brake"),
        ), memory
    if rotation_free(near.pts, spec):
        return (rotate_command(obs, bearing), replace(memory, turning=True, status="turn-in-place")), memory
    clear = clear_for_rotation(near.pts, spec, spec.config.planner.obstacle_margin)
    if clear is not None:
        return (clear, replace(memory, turning=True, status="clear-to-turn")), memory
    return None, memory


# ----------------------------------------------------------------------------- 3. detour


def detour(
    obs: Observation,
    memory: Memory,
    near: Near,
    ro: Rollouts,
    scored: Scored,
    best: int,
    pinned: bool,
    v: float,
    target: np.ndarray,
) -> tuple[Step | None, Memory, int, bool]:
    """Stuck facing an obstacle with the carrot behind it (a robot parked on the plan, say): detour
    along arcs that lead clear of it (free for ``DETOUR_MIN_LEN``) for ``DETOUR_S``, turning in place
    first to a heading that has one if need be, instead of backing off into the same dead end
    again (a DWA livelock). A robot waiting for its turn behind its predecessor waits instead.

    ``ro``/``scored``: this cycle's rollout and scores, ``best`` the arc chosen so far and
    ``pinned`` whether it cannot be driven; ``target`` the carrot (body frame). Returns the step or
    None, and the memory, arc and pinned flag to go on with."""
    spec = obs.spec
    stuck = pinned and v <= 0.05 and memory.backup_until <= obs.t
    if stuck and memory.detour_until <= obs.t and not waiting_turn(memory):
        memory = replace(memory, detour_until=obs.t + DETOUR_S, detour_heading=None)
    if memory.detour_until <= obs.t or memory.backup_until > obs.t:
        return None, memory, best, pinned
    long_arcs = np.isfinite(scored.total) & (ro.length >= DETOUR_MIN_LEN)
    if long_arcs.any() and memory.detour_heading is None:
        return None, memory, int(np.argmin(np.where(long_arcs, scored.total, np.inf))), False
    # (a detour turn takes a while: nobody may be predicted to come into its way either)
    if (
        spec.can_turn_in_place
        and v <= 0.1
        and rotation_free(near.pts, spec)
        and rotation_free(near.pred, spec)
    ):
        th = obs.own.pose.theta
        heading = memory.detour_heading
        if heading is None:
            turn = escape_turn(near.pts, near.pred, spec, target)
            heading = None if turn is None else th + turn
        if heading is not None:
            err = wrap_angle(heading - th)
            if abs(err) > 0.1:
                step = rotate_command(obs, err), replace(memory, detour_heading=heading, status="detour-turn")
                return step, memory, best, pinned
            memory = replace(memory, detour_heading=None)
    return None, memory, best, pinned


def escape_turn(pts: np.ndarray, pred: np.ndarray, spec: RobotSpec, target: np.ndarray) -> float | None:
    """The smallest turn in place (rad, left positive) after which some arc runs at least
    ``DETOUR_MIN_LEN`` clear of the obstacles ``pts`` and ``pred`` (body frame), trying the carrot's
    side first at each size; None when no considered heading has one."""
    pcfg = spec.config.planner
    side = 1.0 if target[1] >= 0.0 else -1.0
    for a in ESCAPE_TURNS:
        for turn in (side * a, -side * a):
            c, s = math.cos(turn), math.sin(turn)
            rot = np.array([[c, -s], [s, c]])  # body frame → frame turned by `turn`: p @ rot
            ro = rollout(
                spec.curvatures,
                pts @ rot,
                spec.body,
                pcfg.obstacle_margin,
                target @ rot,
                pcfg.max_free_path,
                pcfg.max_clearance,
                0.0,
                predicted=pred @ rot if pred.size else None,
            )
            if np.any(ro.length >= DETOUR_MIN_LEN):
                return turn
    return None


# ----------------------------------------------------------------------------- 4.-5. back off


def end_back_off_early(
    obs: Observation, memory: Memory, ro: Rollouts, scored: Scored, best: int, cap: float
) -> Memory:
    """The way ahead cleared while backing off (the robot it backed away from has passed, or its
    turn came: speed cap above 0.05 m/s and the best arc free for ``DETOUR_MIN_LEN``): go on now
    rather than finish a manoeuvre that is no longer needed. Not a car: its back-off is a
    three-point turn that reorients it, and it always finishes it."""
    if (
        memory.backup_until > obs.t
        and obs.spec.can_turn_in_place
        and cap > 0.05
        and math.isfinite(scored.total[best])
        and ro.length[best] >= DETOUR_MIN_LEN
    ):
        return replace(memory, backup_until=-math.inf)
    return memory


def back_off(
    obs: Observation, memory: Memory, near: Near, bearing: float, pinned: bool
) -> tuple[Step | None, Memory]:
    """Recovery of a pinned robot (standing, its best arc too short to drive) or one backing off.

    A robot that can turn in place turns toward the carrot (``bearing``, rad, body frame) if that is
    safe, or moves off to where it can (backing off straight and driving the same arc again would
    cycle against the obstacle for ever); otherwise it backs off, slowly, for ``BACKUP_S`` while
    the way behind is free (0.15 m to start, 0.1 m to go on). A car backs off for 2.5 ×
    ``BACKUP_S`` with the wheels turned away from the carrot (a three-point turn), so that the next
    forward attempt faces the carrot better, where that curve is free (its front swings out: in a
    gap it would swing into the jamb) and else straighter. A car whose inflated rear is blocked
    judges the way behind on its physical footprint: it can only back out. A robot that turns in
    place but cannot move sideways, and could neither turn, nor clear its turning disc, nor back
    off, tries last to clear the disc straight ahead or back with the intruder abeam
    (:func:`clear_for_rotation`)."""
    spec = obs.spec
    own = obs.own
    unpinning = memory.status == "unpinning"  # the last resort below, under way
    standing = max(own.twist.vx, 0.0) <= 0.05
    if not (memory.backup_until > obs.t or (pinned and (standing or unpinning))):
        return None, replace(memory, pinned_since=math.inf) if memory.pinned_since < math.inf else memory
    margin = spec.config.planner.obstacle_margin
    if memory.backup_until <= obs.t and spec.can_turn_in_place and abs(bearing) > 0.15:
        if memory.detour_until <= obs.t and rotation_free(near.pts, spec):
            return (rotate_command(obs, bearing), replace(memory, status="pinned-turn")), memory
        clear = clear_for_rotation(near.pts, spec, margin)
        if clear is not None:
            return (clear, replace(memory, status="clear-to-turn")), memory
    rear = rear_free(near.both, spec, margin)
    if rear < 0.15 and not spec.can_turn_in_place:
        # the margin is soft (as for the arcs): a point beside the margin band's rear corner, not
        # behind the physical body, must not pin a car that can only back out (doorway-lab trial 9:
        # a car nose-on to the wall beside the gap, 0.06 m inflated but 0.39 m physically free)
        rear = rear_free(near.both, spec, 0.0)
    if (rear >= 0.15 and own.twist.vx <= 1e-9) or (memory.backup_until > obs.t and rear >= 0.1):
        backup_s = BACKUP_S if spec.can_turn_in_place else 2.5 * BACKUP_S
        until = memory.backup_until if memory.backup_until > obs.t else obs.t + backup_s
        back = -backup_speed(spec.limits)
        c_back = 0.0
        if not spec.can_turn_in_place:
            wanted = -math.copysign(spec.limits.max_curvature, bearing)
            c_back = reverse_curvature(near.both, spec, margin, wanted)
        return (
            Command(back, 0.0, back * c_back),
            replace(memory, backup_until=until, status="backing-off"),
        ), memory
    if memory.backup_until > obs.t:
        memory = replace(memory, backup_until=-math.inf)
    # the last resort of a robot that turns in place but cannot strafe (a holonomic one's first try
    # already moves out sideways): out of the turning disc along its axis, even with the intruder
    # abeam. Hallway 5, trial 5: a Jackal facing away from the corridor mouth, another 0.68 m off
    # its flank nose-on to it, 0.12 m free behind that one; neither could turn, drive or back off,
    # and they stood until the episode ended as a deadlock. Only after PIN_WAIT_S standing so:
    # taken at once, it also fired amid ordinary turns and crept a Jackal into the wall beside the
    # hallway's mouth (hallway 8, 342c070)
    turns = spec.can_turn_in_place and spec.limits.max_lateral_speed <= 0.0
    if turns and abs(bearing) > 0.15 and pinned and (standing or unpinning):
        if memory.pinned_since == math.inf or obs.t - memory.pinned_seen > 2.5 * obs.dt:
            memory = replace(memory, pinned_since=obs.t)  # a new pin
        memory = replace(memory, pinned_seen=obs.t)
        if unpinning or obs.t - memory.pinned_since >= PIN_WAIT_S:
            keep = own.twist.vx if unpinning else 0.0
            clear = clear_for_rotation(near.pts, spec, margin, either_way=True, keep=keep)
            if clear is not None:
                return (clear, replace(memory, status="unpinning")), memory
    return None, memory


def rear_free(pts: np.ndarray, spec: RobotSpec, margin: float) -> float:
    """Free distance (m) straight backwards for the footprint inflated by ``margin`` (body frame).

    For a car it is negative when a point behind the body already lies inside the margin band:
    a car's back-off is a long counter-steered reverse that it always finishes, and it must not
    ignore what is already that close behind it (a car through the lab gap backed on into the car
    waiting at the gap mouth, 4 cm inside its margin). For a robot that turns in place such points
    are still left out: counting them too changed the two-way rows trial by trial and brought a
    contact into intersection-4way 5 (trial 19, a fast robot passing one that turns), so that is
    left until that contact is understood."""
    if pts.size == 0:
        return math.inf
    rear = spec.footprint.rear - margin
    w = spec.footprint.half_width + margin
    edge = rear if spec.can_turn_in_place else spec.footprint.rear
    behind = (pts[:, 0] <= edge) & (np.abs(pts[:, 1]) <= w)
    if not behind.any():
        return math.inf
    return float(np.min(rear - pts[behind, 0]))


def rotation_free(pts: np.ndarray, spec: RobotSpec) -> bool:
    """True if no obstacle point lies in the disc the footprint sweeps turning in place (body frame)."""
    if pts.size == 0:
        return True
    r = spec.footprint.radius + 0.02
    return bool(np.min(pts[:, 0] ** 2 + pts[:, 1] ** 2) > r * r)


def clear_for_rotation(
    pts: np.ndarray, spec: RobotSpec, margin: float, either_way: bool = False, keep: float = 0.0
) -> Command | None:
    """A slow move straight away from the obstacles inside the disc the footprint sweeps turning in
    place, so that the robot can turn there: sideways and back for a holonomic robot, straight back
    or ahead for one that cannot move sideways, if the way out lies mostly along its axis. With
    ``either_way`` (the last resort of a pinned robot) also when the intruders are abeam: along the
    axis, the way out first, else the other way (an intruder abeam at depth d leaves the disc after
    about √(2·r·d) of travel either way); ``keep`` (m/s, body x) is the move under way, which goes
    on while free (the way out of an intruder abeam flips with every centimetre). None when no
    such move is free (body frame)."""
    if pts.size == 0:
        return None
    r = spec.footprint.radius + 0.02
    d = np.hypot(pts[:, 0], pts[:, 1])
    inside = d < r
    if not inside.any():
        return None
    # away from the intruding points, each weighted by how deep it intrudes
    w = (r - d[inside]) / np.maximum(d[inside], 1e-6)
    away = -np.array([np.sum(w * pts[inside, 0]), np.sum(w * pts[inside, 1])])
    norm = float(np.hypot(*away))
    if norm < 1e-9:
        return None
    ux, uy = away / norm
    lim = spec.limits
    speed = backup_speed(lim)
    if lim.max_lateral_speed > 0.0:
        vx, vy = ux * speed, uy * speed
        if abs(vy) > lim.max_lateral_speed:
            f = lim.max_lateral_speed / abs(vy)
            vx, vy = vx * f, vy * f
        moves = [(vx, vy)]
    elif abs(ux) > 0.5:
        moves = [(math.copysign(speed, ux), 0.0)]
    elif either_way:
        first = math.copysign(speed, keep if keep != 0.0 else ux)
        moves = [(first, 0.0), (-first, 0.0)]
    else:
        return None
    # the move must keep the physical footprint (plus half the margin) off every point
    fp = spec.footprint
    h = 0.5 * margin
    for vx, vy in moves:
        step = 0.1 / max(math.hypot(vx, vy), 1e-9)
        qx = pts[:, 0] - vx * step
        qy = pts[:, 1] - vy * step
        hit = (qx > fp.rear - h) & (qx < fp.front + h) & (np.abs(qy) < fp.half_width + h)
        if not hit.any():
            return Command(vx, vy, 0.0)
    return None


def reverse_curvature(pts: np.ndarray, spec: RobotSpec, margin: float, wanted: float) -> float:
    """The curvature (1/m) for a car backing off: ``wanted`` if backing along it is free for
    ``REVERSE_CHECK`` metres, else half of it, else straight (0, which the rear check covers).

    Backing along curvature c is driving forward along c in the frame mirrored front to back
    (x → −x), with the body's front and rear swapped, so the forward free-path check applies."""
    if pts.size == 0:
        return wanted
    fp = spec.footprint
    body = Body(-fp.rear, -fp.front, fp.half_width).inflate(0.5 * margin)
    mirrored = np.column_stack((-pts[:, 0], pts[:, 1]))
    outside = ~(
        (mirrored[:, 0] > body.rear)
        & (mirrored[:, 0] < body.front)
        & (np.abs(mirrored[:, 1]) < body.half_width)
    )
    mirrored = mirrored[outside]
    for c in (wanted, 0.5 * wanted):
        if free_path_lengths(np.array([c]), mirrored, body, REVERSE_CHECK)[0] >= REVERSE_CHECK:
            return c
    return 0.0
