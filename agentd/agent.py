"""``decide(observation, memory) -> (command, memory)``: one robot's bi-level step.

This is the only place where the navigation method lives. It is deterministic and does no I/O:
everything a robot knows at time t is in the :class:`Observation` (its own state, what it observed
of the others, its goal, its static spec and the static world), and everything it must remember
between cycles is in the returned :class:`Memory` value. The simulator, the daemon and the tests
all call this same function.

One cycle:

1. global plan: A* on the navigation graph (replanned only when the goal changes or the robot
   strays more than ``max_plan_deviation`` from the plan);
2. pure-pursuit carrot on the plan;
3. top level: the priority policy of the named planner gives a speed cap (``only-local``: none);
4. bottom level: constant-curvature arc rollouts against walls and other robots, scored by the
   named critics; turn in place where the kinematics allow; the 1-D time-optimal speed controller
   under the (σ-constrained) speed limit; halt when no arc is free.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from agentd.core.config import RobotConfig
from agentd.core.geometry import boxes_near, relative, to_body
from agentd.core.types import Command, Footprint, KinematicModel, Limits, Pose, RobotState
from agentd.planner.arcs import Body, free_path_lengths, rollout, sample_curvatures
from agentd.planner.carrot import carrot, closest_segment, shortcut_start, visible_carrot
from agentd.planner.critics import score
from agentd.planner.obstacles import WallCloud, robots_points
from agentd.planner.speed import stopping_distance, time_optimal_speed
from agentd.planner.window import yaw_window
from agentd.priority.conflict import EXIT_DIST, EXIT_HEADING, Fleet, zone_view
from agentd.priority.policy import snupi_priority


@dataclass(frozen=True)
class WorldModel:
    """The static world a robot plans in: walls (M, 4) and their point cloud, the navigation graph,
    and the conflict zones (map frame, metres)."""

    name: str
    walls: np.ndarray
    cloud: WallCloud
    graph: Any  # agentd.world.NavGraph
    zones: tuple[Any, ...] = ()
    #: (Z, 4) every zone's bounding box (xmin, ymin, xmax, ymax), m; derived, read-only
    zone_boxes: np.ndarray = field(init=False, repr=False, compare=False)
    #: (Z,) the index of the first zone equal to each zone (its own index unless duplicated)
    zone_first: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        boxes = np.array([z.bbox() for z in self.zones], dtype=float).reshape(-1, 4)
        boxes.setflags(write=False)
        object.__setattr__(self, "zone_boxes", boxes)
        first = tuple(next(j for j, o in enumerate(self.zones) if o == z) for z in self.zones)
        object.__setattr__(self, "zone_first", first)

    @classmethod
    def from_map(cls, mapdata: Any, zones: tuple[Any, ...] = (), spacing: float = 0.05) -> WorldModel:
        return cls(
            mapdata.name, mapdata.walls, WallCloud.from_segments(mapdata.walls, spacing), mapdata.graph, zones
        )


@dataclass(frozen=True)
class RobotSpec:
    """A robot's static description: its config and what is derived from it once."""

    robot_id: str
    config: RobotConfig
    planner: str = "snupi"
    footprint: Footprint = field(init=False)
    limits: Limits = field(init=False)
    body: Body = field(init=False)
    curvatures: np.ndarray = field(init=False, repr=False)
    #: the critics' (name, weight) pairs of ``config.planner.weights``, in config order
    weights: tuple[tuple[str, float], ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        fp = self.config.footprint_obj()
        lim = self.config.limits_obj()
        object.__setattr__(self, "footprint", fp)
        object.__setattr__(self, "limits", lim)
        object.__setattr__(self, "body", Body(fp.front, fp.rear, fp.half_width))
        curv = sample_curvatures(lim.max_curvature, self.config.planner.num_arcs)
        curv.setflags(write=False)
        object.__setattr__(self, "curvatures", curv)
        object.__setattr__(self, "weights", tuple(self.config.planner.weights.model_dump().items()))

    @property
    def model(self) -> KinematicModel:
        return self.config.kinematics.model

    @property
    def can_turn_in_place(self) -> bool:
        return self.model is not KinematicModel.ACKERMANN


@dataclass(frozen=True)
class Observation:
    """What robot ``own.robot_id`` knows at time ``t`` (s).

    ``own``: its own localized state (map frame pose, body-frame twist). ``others``: the latest
    observed states of the other robots (possibly late, noisy or stale). ``goal``: (x, y) in the map
    frame, or None to stand still. ``dt``: the control period (s).
    """

    t: float
    own: RobotState
    others: tuple[RobotState, ...]
    goal: tuple[float, float] | None
    spec: RobotSpec
    world: WorldModel
    dt: float = 0.025


@dataclass(frozen=True)
class Memory:
    """What persists between cycles. ``status`` explains the last command (for logs and diag)."""

    plan: np.ndarray | None = None
    plan_goal: tuple[float, float] | None = None
    progress: int = 0
    turning: bool = False
    arrived: bool = False
    status: str = "idle"
    backup_until: float = -math.inf  # s, the end of a back-off manoeuvre
    detour_until: float = -math.inf  # s, the end of a detour around an obstacle on the plan
    detour_heading: float | None = None  # rad (map frame), turn in place to this to start the detour
    priority: Any = None  # owned by the planner's priority policy
    last_curvature: float = 0.0


#: A priority policy: (observation, memory, carrot, plan) -> (speed cap m/s, new priority memory).
PriorityPolicy = Callable[[Observation, Memory], tuple[float, Any]]


def _no_priority(obs: Observation, memory: Memory) -> tuple[float, Any]:
    return math.inf, None


PLANNERS: dict[str, PriorityPolicy] = {"only-local": _no_priority, "snupi": snupi_priority}


def register_planner(name: str, policy: PriorityPolicy) -> None:
    """Register a planner: the local planner run under ``policy``'s speed cap."""
    PLANNERS[name] = policy


def _brake(v: float, spec: RobotSpec, dt: float) -> float:
    return max(0.0, v - spec.limits.max_decel * dt)


def _stop_command(obs: Observation) -> Command:
    """Brake at the deceleration limit, no turning (graph_navigation's Halt)."""
    return Command(_brake(obs.own.twist.vx, obs.spec, obs.dt), 0.0, 0.0)


def _rotate_command(obs: Observation, heading_error: float) -> Command:
    """Turn in place: 1-D time-optimal control of the heading error under ω and α limits."""
    lim = obs.spec.limits
    w_now = obs.own.twist.omega
    w_des = math.copysign(
        min(lim.max_omega, math.sqrt(2.0 * lim.max_alpha * abs(heading_error))), heading_error
    )
    dw = lim.max_alpha * obs.dt
    w = min(max(w_des, w_now - dw), w_now + dw)
    return Command(0.0, 0.0, w)


def _obstacle_points(obs: Observation, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle points (map frame) within about ``reach`` metres of the robot: (walls and other
    robots now, other robots predicted along their observed velocity)."""
    own = obs.own.pose
    spacing = obs.spec.config.planner.point_spacing
    horizon = obs.spec.config.planner.prediction_horizon
    walls = obs.world.cloud.near(own.x, own.y, reach)
    near = [
        o
        for o in obs.others
        if math.hypot(o.pose.x - own.x, o.pose.y - own.y) - o.footprint.radius - o.twist.speed * horizon
        <= reach
    ]
    if not near:
        return walls, np.zeros((0, 2))
    now, ahead = robots_points(near, spacing, horizon, inflate=obs.spec.config.planner.robot_margin)
    return np.concatenate((walls, now)), ahead


def decide(obs: Observation, memory: Memory) -> tuple[Command, Memory]:
    """One control cycle: the command for the next period and the memory for the next cycle."""
    spec = obs.spec
    pcfg = spec.config.planner
    own = obs.own
    if not own.pose.is_finite() or not own.twist.is_finite():
        return Command(), replace(memory, status="invalid-own-state")
    if obs.goal is None:
        return _stop_command(obs), replace(memory, status="no-goal")

    pos = np.array([own.pose.x, own.pose.y])
    goal = (float(obs.goal[0]), float(obs.goal[1]))
    if memory.plan_goal != goal:
        memory = Memory(priority=memory.priority)  # a new goal: forget plan and arrival

    dist_goal = math.hypot(goal[0] - pos[0], goal[1] - pos[1])
    if memory.arrived or dist_goal <= pcfg.goal_tolerance:
        _, prio = PLANNERS[spec.planner](obs, replace(memory, arrived=True))
        parked = replace(memory, arrived=True, plan_goal=goal, status="arrived", priority=prio)
        away = _face_away_from_zones(obs) if spec.planner != "only-local" else None
        if away is not None and abs(own.twist.vx) <= 0.05:
            return _rotate_command(obs, away), replace(parked, status="arrived-face-away")
        return _stop_command(obs), parked

    # 1. global plan
    plan, progress = memory.plan, memory.progress
    if plan is not None:
        progress, _, deviation = closest_segment(plan, pos, min(progress, max(len(plan) - 2, 0)))
        if deviation > pcfg.max_plan_deviation:
            plan = None
    if plan is None:
        try:
            plan = obs.world.graph.plan(pos, np.array(goal))
        except ValueError:  # NoPathError is a MapError is a ValueError
            return _stop_command(obs), replace(memory, plan=None, plan_goal=goal, status="no-path")
        hw = spec.footprint.half_width + pcfg.obstacle_margin
        cloud = obs.world.cloud
        plan = shortcut_start(plan, lambda c, r: cloud.near(float(c[0]), float(c[1]), r), hw, SHORTCUT_LEN)
        plan.setflags(write=False)
        progress = 0

    # 2. carrot
    target_map, progress = carrot(plan, pos, pcfg.carrot_dist, progress)
    if pcfg.carrot_line_of_sight:
        hw = spec.footprint.half_width + pcfg.obstacle_margin
        walls_near = obs.world.cloud.near(own.pose.x, own.pose.y, pcfg.carrot_dist + hw)
        target_map = visible_carrot(plan, pos, target_map, progress, walls_near, hw)
    memory = replace(memory, plan=plan, plan_goal=goal, progress=progress)

    # 3. top level: speed cap from the priority policy
    cap, prio = PLANNERS[spec.planner](obs, memory)
    memory = replace(memory, priority=prio)

    # 4. bottom level
    th = own.pose.theta
    target = to_body(target_map[None, :], own.pose.x, own.pose.y, th)[0]
    bearing = math.atan2(target[1], target[0])
    v = max(own.twist.vx, 0.0)
    lim = spec.limits
    # the longest arc is capped near the carrot (≤ π/2·|target| on a quarter circle) or at the
    # stopping distance; points beyond it plus the body's reach cannot matter
    longest = min(pcfg.max_free_path, max(1.6 * math.hypot(target[0], target[1]), 0.0))
    longest = max(longest, stopping_distance(v, lim.max_decel))
    reach = longest + spec.footprint.radius + pcfg.obstacle_margin + pcfg.max_clearance
    now_map, pred_map = _obstacle_points(obs, reach)
    pts = to_body(now_map, own.pose.x, own.pose.y, th) if len(now_map) else np.zeros((0, 2))
    pred = to_body(pred_map, own.pose.x, own.pose.y, th) if len(pred_map) else np.zeros((0, 2))
    pts_and_pred = np.concatenate((pts, pred)) if pred.size else pts  # what a back-off must not hit

    if spec.can_turn_in_place and cap <= 0.05 and v <= 0.3 and _in_the_way(obs, memory):
        # held for its turn right in the way of a robot whose turn comes first and that comes
        # toward it (the oncoming batch of a head-on zone, leaving the zone where it waits): back
        # off straight while that lasts and the way behind is free, to let it out
        rear = _rear_free(pts_and_pred, spec, pcfg.obstacle_margin)
        if rear >= 0.15:
            back = -min(BACKUP_SPEED, lim.max_speed)
            return Command(back, 0.0, 0.0), replace(memory, status="make-way")

    if spec.can_turn_in_place:
        fov = math.radians(pcfg.local_fov_deg)
        turning = memory.turning
        if not turning and abs(bearing) > fov and memory.detour_until <= obs.t:
            turning = True
        elif turning and abs(bearing) < math.radians(10.0):
            turning = False
        if turning:
            if v > 0.1:
                return Command(_brake(v, spec, obs.dt), 0.0, 0.0), replace(
                    memory, turning=True, status="turn-brake"
                )
            if _rotation_free(pts, spec):
                return _rotate_command(obs, bearing), replace(memory, turning=True, status="turn-in-place")
            clear = _clear_for_rotation(pts, spec, pcfg.obstacle_margin)
            if clear is not None:
                return clear, replace(memory, turning=True, status="clear-to-turn")
            # a robot too close to turn in place would wait for ever (the others may be waiting for
            # it): plan an arc this cycle instead (its recovery backs off when pinned), and try
            # turning again next cycle
        elif memory.turning:
            memory = replace(memory, turning=False)

    stop_d = stopping_distance(v, lim.max_decel)
    ro = rollout(
        spec.curvatures,
        pts,
        spec.body,
        pcfg.obstacle_margin,
        target,
        pcfg.max_free_path,
        pcfg.max_clearance,
        stop_d,
        predicted=pred,
    )
    scored = score(ro, target, dict(spec.weights), _path_heading(plan, target_map, progress) - th)
    best = int(np.argmin(scored.total))
    if pcfg.yaw_slip is not None:
        # the dynamic window: of the arcs the robot can follow from here (its yaw rate ramps), the
        # best; if none of those is free, the best of all (the speed controller brakes for it)
        kappa = own.twist.omega / v if v > 0.1 else memory.last_curvature
        window = yaw_window(ro.curvature, v, own.twist.omega, kappa, lim, spec.model, obs.dt, pcfg.yaw_slip)
        in_window = np.where(window, scored.total, np.inf)
        if not window[best] and np.isfinite(in_window).any():
            best = int(np.argmin(in_window))
    min_len = max(0.1, stop_d + 0.05)
    pinned = not math.isfinite(scored.total[best]) or ro.length[best] < min_len
    stuck = pinned and v <= 0.05 and memory.backup_until <= obs.t
    if stuck and memory.detour_until <= obs.t and not _waiting_turn(memory):
        # stuck facing an obstacle with the carrot behind it (a robot parked on the plan, say):
        # detour along arcs that lead clear of it for a while, turning in place first to a heading
        # that has one if need be, instead of backing off into the same dead end again (a DWA
        # livelock); a robot waiting for its turn behind its predecessor waits instead
        memory = replace(memory, detour_until=obs.t + DETOUR_S, detour_heading=None)
    if memory.detour_until > obs.t and memory.backup_until <= obs.t:
        long_arcs = np.isfinite(scored.total) & (ro.length >= DETOUR_MIN_LEN)
        if long_arcs.any() and memory.detour_heading is None:
            best = int(np.argmin(np.where(long_arcs, scored.total, np.inf)))
            pinned = False
        elif spec.can_turn_in_place and v <= 0.1 and _rotation_free(pts, spec) and _rotation_free(pred, spec):
            # (a detour turn takes a while: nobody may be predicted to come into its way either)
            heading = memory.detour_heading
            if heading is None:
                turn = _escape_turn(pts, pred, spec, target)
                heading = None if turn is None else th + turn
            if heading is not None:
                err = math.atan2(math.sin(heading - th), math.cos(heading - th))
                if abs(err) > 0.1:
                    return _rotate_command(obs, err), replace(
                        memory, detour_heading=heading, status="detour-turn"
                    )
                memory = replace(memory, detour_heading=None)
    if (
        memory.backup_until > obs.t
        and spec.can_turn_in_place  # a car's back-off is a three-point turn: it reorients the car
        and cap > 0.05
        and math.isfinite(scored.total[best])
        and ro.length[best] >= DETOUR_MIN_LEN
    ):
        # the way ahead cleared while backing off (the robot it backed away from has passed, or
        # its turn came): go on now rather than finish a manoeuvre that is no longer needed
        memory = replace(memory, backup_until=-math.inf)
    if memory.backup_until > obs.t or (pinned and v <= 0.05):
        # recovery: a robot that can turn in place turns toward the carrot if that is safe;
        # otherwise it backs off a little (straight back, slowly) if the way behind is free
        if (
            memory.backup_until <= obs.t
            and memory.detour_until <= obs.t
            and spec.can_turn_in_place
            and abs(bearing) > 0.15
            and _rotation_free(pts, spec)
        ):
            return _rotate_command(obs, bearing), replace(memory, status="pinned-turn")
        if memory.backup_until <= obs.t and spec.can_turn_in_place and abs(bearing) > 0.15:
            # it must turn but cannot here: move off to where it can (backing off straight and
            # driving the same arc again would cycle against the obstacle for ever)
            clear = _clear_for_rotation(pts, spec, pcfg.obstacle_margin)
            if clear is not None:
                return clear, replace(memory, status="clear-to-turn")
        rear = _rear_free(pts_and_pred, spec, pcfg.obstacle_margin)
        if (rear >= 0.15 and own.twist.vx <= 1e-9) or (memory.backup_until > obs.t and rear >= 0.1):
            backup_s = BACKUP_S if spec.can_turn_in_place else 2.5 * BACKUP_S
            until = memory.backup_until if memory.backup_until > obs.t else obs.t + backup_s
            back = -min(BACKUP_SPEED, lim.max_speed)
            # a car backs off with the wheels turned away from the carrot (a three-point turn),
            # so that the next forward attempt faces the carrot better, where that curve is free
            # (its front swings out: in a gap it would swing into the jamb) and else straighter
            c_back = 0.0
            if not spec.can_turn_in_place:
                c_back = _reverse_curvature(
                    pts_and_pred, spec, pcfg.obstacle_margin, -math.copysign(lim.max_curvature, bearing)
                )
            return Command(back, 0.0, back * c_back), replace(
                memory, backup_until=until, status="backing-off"
            )
        if memory.backup_until > obs.t:
            memory = replace(memory, backup_until=-math.inf)
    if not math.isfinite(scored.total[best]):
        # no arc can be stopped on in time: brake as hard as allowed along the arc with the most
        # room (braking straight would leave the curve the robot is on, e.g. into a door jamb)
        c_room = float(ro.curvature[int(np.argmax(ro.free_path))])
        v_b = _brake(v, spec, obs.dt)
        return Command(v_b, 0.0, v_b * c_room), replace(memory, status="blocked", last_curvature=c_room)

    c = float(ro.curvature[best])
    v_max = min(lim.max_speed, cap, obs.world.graph.max_speed_near(pos))
    if abs(c) > 1e-9:
        v_max = min(v_max, lim.max_omega / abs(c))
    # the yaw rate reaches the arc's (v·c) only at max_alpha: drive slowly enough that it does so
    # within ``turn_lag`` metres, or the robot leaves the arc it checked (into a door jamb)
    dw_per_v = abs(c - own.twist.omega / v) if v > 0.05 else abs(c)
    if spec.can_turn_in_place and pcfg.turn_lag is not None and dw_per_v > 1e-6:
        v_max = min(v_max, max(TURN_CREEP, math.sqrt(lim.max_alpha * pcfg.turn_lag / dw_per_v)))
    v_cmd = time_optimal_speed(v, float(ro.length[best]), v_max, lim.max_accel, lim.max_decel, obs.dt)
    w_now = own.twist.omega
    if spec.can_turn_in_place and abs(v_cmd * c - w_now) > lim.max_alpha * obs.dt * 1.5 and v <= 0.3:
        # still spinning from a turn in place: the yaw rate cannot follow this arc yet, and driving
        # on while it winds down would leave the checked arc; settle the yaw rate first
        return Command(_brake(v, spec, obs.dt), 0.0, v_cmd * c), replace(memory, status="settle-yaw")
    return Command(v_cmd, 0.0, v_cmd * c), replace(memory, status="goto", last_curvature=c)


SHORTCUT_LEN = 3.0  # m: a new plan's vertices this close (along it) to its start may be skipped
BACKUP_S = 0.8  # s a pinned robot backs off for
DETOUR_S = 3.0  # s a stuck robot keeps to the arcs that lead clear of the obstacle
DETOUR_MIN_LEN = 0.6  # m: the free length of an arc that counts as a way round
BACKUP_SPEED = 0.25  # m/s
REVERSE_CHECK = 0.3  # m of a car's curved back-off that must be free
MAKE_WAY_DIST = 2.5  # m: a waiting robot this far ahead of an oncoming robot with the right of way backs off
MAKE_WAY_SPEED = 0.3  # m/s: ... if that robot moves at least this fast
MAKE_WAY_NEAR = 1.5  # m: ... or this far ahead of one that stands, facing it
TURN_CREEP = 0.3  # m/s: a robot may always go this fast while its yaw rate catches up with an arc


def _waiting_turn(memory: Memory) -> bool:
    """True when the robot is in a conflict and not first in σ: what blocks it is most likely the
    robot whose turn comes before its own, and it should wait behind it, not drive round it."""
    sigma = getattr(memory.priority, "sigma", None)
    return bool(sigma) and max(sigma.values()) > 1


def _in_the_way(obs: Observation, memory: Memory) -> bool:
    """True if a robot ahead of this one in σ (at a zone where this one waits) moves toward it and
    this one stands in its lane: within ``MAKE_WAY_DIST`` ahead of it (``MAKE_WAY_NEAR`` ahead of
    its heading if it stands) and closer to its line of travel than their half widths plus
    margins (map frame)."""
    prio = memory.priority
    views = getattr(prio, "sigma_views", None) or {}
    sigma = getattr(prio, "sigma", None) or {}
    first: set[str] = set()
    for zone, order in views.items():
        turn = sigma.get(zone, 1)
        first.update(order[: turn - 1])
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


def _face_away_from_zones(obs: Observation) -> float | None:
    """Heading error (rad) to turn a parked robot by so that it faces away from the conflict zones
    near it, or None when it already does (or is near none, or cannot turn in place).

    Conflict membership is judged from pose and heading (agentd.priority.conflict), so a robot
    parked at its goal facing a zone would stay in its conflict set for good, and the robots
    behind it in σ would wait for it for ever; facing away, it leaves the set.
    """
    if not obs.spec.can_turn_in_place or not obs.world.zones:
        return None
    pcfg = obs.spec.config.priority
    own = obs.own.pose
    fleet = Fleet.of([obs.own])
    tol = math.radians(pcfg.heading_tol_deg) + EXIT_HEADING
    reach = pcfg.detect_dist + EXIT_DIST
    # only zones whose bounding box is within reach can hold it (vectorized pre-filter)
    for k in np.flatnonzero(boxes_near(obs.world.zone_boxes, np.array([[own.x, own.y]]), reach)):
        zone = obs.world.zones[k]
        view = zone_view(zone, fleet, reach, tol)
        if view.inside[0] or not view.member[0]:
            continue
        cx, cy = zone.centroid
        away = math.atan2(own.y - cy, own.x - cx)
        return math.atan2(math.sin(away - own.theta), math.cos(away - own.theta))
    return None


#: Turns in place (rad) a stuck robot considers for a detour, nearest first.
ESCAPE_TURNS = tuple(math.radians(a) for a in (30.0, 55.0, 80.0))


def _escape_turn(pts: np.ndarray, pred: np.ndarray, spec: RobotSpec, target: np.ndarray) -> float | None:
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


def _rear_free(pts: np.ndarray, spec: RobotSpec, margin: float) -> float:
    """Free distance (m) straight backwards for the footprint inflated by ``margin`` (body frame)."""
    if pts.size == 0:
        return math.inf
    rear = spec.footprint.rear - margin
    w = spec.footprint.half_width + margin
    behind = (pts[:, 0] <= rear) & (np.abs(pts[:, 1]) <= w)
    if not behind.any():
        return math.inf
    return float(np.min(rear - pts[behind, 0]))


def _rotation_free(pts: np.ndarray, spec: RobotSpec) -> bool:
    """True if no obstacle point lies in the disc the footprint sweeps turning in place (body frame)."""
    if pts.size == 0:
        return True
    r = spec.footprint.radius + 0.02
    return bool(np.min(pts[:, 0] ** 2 + pts[:, 1] ** 2) > r * r)


def _clear_for_rotation(pts: np.ndarray, spec: RobotSpec, margin: float) -> Command | None:
    """A slow move straight away from the obstacles inside the disc the footprint sweeps turning in
    place, so that the robot can turn there: sideways and back for a holonomic robot, straight back
    or ahead for one that cannot move sideways. None when no such move is free (body frame)."""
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
    speed = min(BACKUP_SPEED, lim.max_speed)
    if lim.max_lateral_speed > 0.0:
        vx, vy = ux * speed, uy * speed
        if abs(vy) > lim.max_lateral_speed:
            f = lim.max_lateral_speed / abs(vy)
            vx, vy = vx * f, vy * f
    elif abs(ux) > 0.5:
        vx, vy = math.copysign(speed, ux), 0.0
    else:
        return None
    # the move must keep the physical footprint (plus half the margin) off every point
    fp = spec.footprint
    h = 0.5 * margin
    step = 0.1 / max(math.hypot(vx, vy), 1e-9)
    qx = pts[:, 0] - vx * step
    qy = pts[:, 1] - vy * step
    hit = (qx > fp.rear - h) & (qx < fp.front + h) & (np.abs(qy) < fp.half_width + h)
    if hit.any():
        return None
    return Command(vx, vy, 0.0)


def _path_heading(plan: np.ndarray, point: np.ndarray, from_segment: int) -> float:
    """Direction (rad, map frame) of the plan segment nearest ``point`` (at or after ``from_segment``)."""
    if len(plan) < 2:
        return 0.0
    k, _, _ = closest_segment(plan, point, min(from_segment, len(plan) - 2))
    d = plan[k + 1] - plan[k]
    return math.atan2(float(d[1]), float(d[0]))


def _reverse_curvature(pts: np.ndarray, spec: RobotSpec, margin: float, wanted: float) -> float:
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
