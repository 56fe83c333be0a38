"""``decide(observation, memory) -> (command, memory)``: one robot's bi-level step.

This is the only place where the navigation method lives. It is deterministic and does no I/O:
everything a robot knows at time t is in the :class:`Observation` (its own state, what it observed
of the others, its goal, its static spec and the static world), and everything it must remember
between cycles is in the returned :class:`Memory` value. The simulator, the daemon and the tests
all call this same function.

One cycle:

1. global plan: A* on the navigation graph (replanned only when the goal changes or the robot
   strays more than ``max_plan_deviation`` from the plan);
2. pure-pursuit carrot on the plan (a car, or a robot set to line up, ``planner.line_up_slack``,
   near a tight gap: the carrot of the path it searched,
   :mod:`agentd.manoeuvre`);
3. top level: the priority policy of the named planner gives a speed cap (``only-local``: none);
4. bottom level: constant-curvature arc rollouts against walls and other robots, scored by the
   named critics, the best within the dynamic window; the 1-D time-optimal speed controller under
   the (σ-constrained) speed limit; halt when no arc is free. The exceptions (make way, turn in
   place, detour, back off) are the recovery manoeuvres of :mod:`agentd.recovery`; a robot with
   a searched path drives that path (:func:`agentd.manoeuvre.follow`); a robot the
   top level tells to stand aside (:mod:`agentd.priority.aside`) drives to its holding spot
   instead of the carrot and waits there facing the lane (:attr:`Hold.lane`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from agentd import manoeuvre
from agentd.core.config import RobotConfig
from agentd.core.geometry import advance_pose, boxes_near, to_body, wrap_angle
from agentd.core.types import Command, Footprint, KinematicModel, Limits, Pose, RobotState
from agentd.manoeuvre import CarPathState
from agentd.planner.arcs import Body, Rollouts, rollout, sample_curvatures
from agentd.planner.carrot import carrot, closest_segment, lineup_carrot, shortcut_start, visible_carrot
from agentd.planner.critics import score
from agentd.planner.obstacles import WallCloud, robots_points
from agentd.planner.speed import margin_speed_limit, stopping_distance, time_optimal_speed
from agentd.planner.window import lateral_speed_limit, lateral_window, yaw_window
from agentd.priority.conflict import EXIT_DIST, EXIT_HEADING, MAX_PREDICT_S, Fleet, zone_view
from agentd.priority.policy import snupi_priority
from agentd.recovery import (
    Near,
    back_off,
    brake,
    detour,
    end_back_off_early,
    make_way,
    rotate_command,
    rotation_free,
    turn_in_place,
    turns_around,
)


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

    def walls_near(self, centre: np.ndarray, radius: float) -> np.ndarray:
        """Wall points (K, 2) within ``radius`` m of ``centre`` (map frame, m)."""
        return self.cloud.near(float(centre[0]), float(centre[1]), radius)

    @classmethod
    def from_map(cls, mapdata: Any, zones: tuple[Any, ...] = (), spacing: float = 0.05) -> WorldModel:
        return cls(
            mapdata.name, mapdata.walls, WallCloud.from_segments(mapdata.walls, spacing), mapdata.graph, zones
        )


# m: by default (planner.line_up_slack unset), a car lines up with a plan segment whose walls come
# this close beyond its margin
LINEUP_SLACK = 0.15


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
    #: the slack (m) within which a plan segment's walls make it tight, so that the robot lines up
    #: with it and searches its way through (``planner.line_up_slack``; unset: ``LINEUP_SLACK`` for
    #: a car, None, never, for a robot that turns in place)
    line_up: float | None = field(init=False, repr=False)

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
        slack = self.config.planner.line_up_slack
        if slack is None and not self.can_turn_in_place:
            slack = LINEUP_SLACK
        object.__setattr__(self, "line_up", slack)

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
    frame, or None to stand still. ``dt``: the control period (s). ``arrived``: every state of the
    others received since the last cycle, in order of arrival (the latest ones included; a source
    that keeps only the latest leaves it empty): the states between the latest ones, which the
    priority layer uses to judge everyone at one common stamp (``agentd.priority.align``).
    """

    t: float
    own: RobotState
    others: tuple[RobotState, ...]
    goal: tuple[float, float] | None
    spec: RobotSpec
    world: WorldModel
    dt: float = 0.025
    arrived: tuple[RobotState, ...] = ()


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
    pinned_since: float = math.inf  # s, since when it has stood pinned with no recovery (recovery.back_off)
    pinned_seen: float = -math.inf  # s, the last cycle it did so
    priority: Any = None  # owned by the planner's priority policy
    last_curvature: float = 0.0
    car: CarPathState = field(default_factory=CarPathState)  # a car's manoeuvre (agentd.manoeuvre)


#: A priority policy: (observation, memory, carrot, plan) -> (speed cap m/s, new priority memory).
PriorityPolicy = Callable[[Observation, Memory], tuple[float, Any]]


def _no_priority(obs: Observation, memory: Memory) -> tuple[float, Any]:
    return math.inf, None


PLANNERS: dict[str, PriorityPolicy] = {"only-local": _no_priority, "snupi": snupi_priority}


def register_planner(name: str, policy: PriorityPolicy) -> None:
    """Register a planner: the local planner run under ``policy``'s speed cap."""
    PLANNERS[name] = policy


def _stop_command(obs: Observation) -> Command:
    """Brake at the deceleration limit, no turning (graph_navigation's Halt)."""
    return Command(brake(obs.own.twist.vx, obs.spec, obs.dt), 0.0, 0.0)


def _obstacle_points(obs: Observation, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle points (map frame) within about ``reach`` metres of the robot: (walls and other
    robots now, other robots predicted along their observed velocity)."""
    own = obs.own.pose
    walls = obs.world.cloud.near(own.x, own.y, reach)
    now, ahead = _robot_points(obs, reach)
    return np.concatenate((walls, now)), ahead


def _robot_points(
    obs: Observation,
    reach: float,
    moving: bool | None = None,
    grow: bool = True,
    unpredicted: frozenset[str] = frozenset(),
    lead: frozenset[str] = frozenset(),
) -> tuple[np.ndarray, np.ndarray]:
    """The other robots' outline points (map frame) within about ``reach`` metres: (now, predicted
    along their observed velocity), grown by the robot margin (unless not ``grow``); with
    ``moving`` only the robots faster (True) or slower (False) than ``manoeuvre.STILL``. The robots
    ``unpredicted`` (ids) count where they are now only, not where their velocity would take them;
    the robots ``lead`` (ids) count only where they would stop braking now at ``planner.lead_decel``
    (:func:`_at_its_stop`)."""
    own = obs.own.pose
    spacing = obs.spec.config.planner.point_spacing
    horizon = obs.spec.config.planner.prediction_horizon
    near = [
        o
        for o in obs.others
        if math.hypot(o.pose.x - own.x, o.pose.y - own.y) - o.footprint.radius - o.twist.speed * horizon
        <= reach
        and (moving is None or (o.twist.speed >= manoeuvre.STILL) == moving)
    ]
    if not near:
        return np.zeros((0, 2)), np.zeros((0, 2))
    near = [_brought_forward(o, obs.t - o.stamp - obs.dt) for o in near]
    if lead:
        decel = obs.spec.config.planner.lead_decel
        near = [_at_its_stop(o, decel) if o.robot_id in lead else o for o in near]
        unpredicted = unpredicted | lead
    grown = obs.spec.config.planner.robot_margin if grow else 0.0
    if not unpredicted:
        return robots_points(near, spacing, horizon, inflate=grown)
    predicted = [o for o in near if o.robot_id not in unpredicted]
    held = [o for o in near if o.robot_id in unpredicted]
    now, ahead = robots_points(predicted, spacing, horizon, inflate=grown)
    held_now, _ = robots_points(held, spacing, 0.0, inflate=grown)
    return (np.concatenate([now, held_now]) if len(held_now) else now), ahead


def _in_body(points: np.ndarray, pose: Pose) -> np.ndarray:
    """Map-frame points (K, 2) in the body frame of ``pose`` (m)."""
    return to_body(points, pose.x, pose.y, pose.theta) if len(points) else np.zeros((0, 2))


def _leading(obs: Observation, first: frozenset[str]) -> frozenset[str]:
    """The robots ahead of this one in σ (ids in ``first``) that are in front of it (along its
    heading) and drive away from it (their velocity has a component along the line from it to
    them): the robots it follows through a zone rather than meets."""
    own = obs.own.pose
    c, sn = math.cos(own.theta), math.sin(own.theta)
    out = set()
    for o in obs.others:
        if o.robot_id not in first or o.stale or not (o.pose.is_finite() and o.twist.is_finite()):
            continue
        rx, ry = o.pose.x - own.x, o.pose.y - own.y
        vel = o.world_velocity()
        if rx * c + ry * sn > 0.0 and rx * vel[0] + ry * vel[1] > 0.0:
            out.add(o.robot_id)
    return frozenset(out)


def _at_its_stop(other: RobotState, decel: float) -> RobotState:
    """``other`` moved along its velocity by its stopping distance at ``decel`` (m/s²; the robot
    config's ``planner.lead_decel``, the hardest braking of any kind in the fleet): where it would
    come to rest at the soonest if it braked now. A car that keeps its own stopping distance from
    there stays behind where the robot ahead is, with its margins, even if that robot brakes as
    hard as it can (the bundled kinds: the F1/10 at 6 m/s², the Jackal at 4, the Spot at 1). Held
    off where the robot ahead is now, as from a wall, it stops before the gap the robot ahead is
    driving through (doorway-lab seed 1, trial 5: the second car braked from 1.1 m/s to a stop
    0.8 m before the gap at 1.35 s, while the first drove through it)."""
    vel = other.world_velocity()
    speed = math.hypot(vel[0], vel[1])
    if speed < 1e-6:
        return other
    d = speed / (2.0 * decel)  # = speed² / (2 a) / speed, the factor on the velocity
    p = other.pose
    return replace(other, pose=Pose(p.x + vel[0] * d, p.y + vel[1] * d, p.theta))


def _brought_forward(other: RobotState, extra: float) -> RobotState:
    """``other`` moved along its observed twist for ``extra`` seconds: the part of its observation's
    age beyond one control period (the nominal gossip latency, which the robot margin and the
    prediction already cover). Under 100 ms of latency a robot otherwise avoids where the others
    were 75 ms ago, 0.15 m behind a robot at 2 m/s (noisy doorway 10, trial 21: a contact between
    two robots driving off side by side). Stale robots, and ages beyond ``MAX_PREDICT_S`` (a
    clock that disagrees), are left where they were seen."""
    if other.stale or not (1e-6 < extra <= MAX_PREDICT_S):
        return other
    p, tw = other.pose, other.twist
    x, y, th = advance_pose(p.x, p.y, p.theta, tw.vx, tw.vy, tw.omega, extra)
    return replace(other, pose=Pose(x, y, wrap_angle(th)))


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
            return rotate_command(obs, away), replace(parked, status="arrived-face-away")
        return _stop_command(obs), parked

    # 1. global plan
    plan, progress = memory.plan, memory.progress
    line_up = spec.line_up  # a car always; a long robot that turns in place (Spot) if set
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
        if line_up is not None:  # it keeps the vertex that lines it up with a tight gap
            hw += line_up
        plan = shortcut_start(plan, obs.world.walls_near, hw, SHORTCUT_LEN)
        plan.setflags(write=False)
        progress = 0

    # 2. carrot
    target_map, progress = carrot(plan, pos, pcfg.carrot_dist, progress)
    if pcfg.carrot_line_of_sight:
        hw = spec.footprint.half_width + pcfg.obstacle_margin
        walls_near = obs.world.cloud.near(own.pose.x, own.pose.y, pcfg.carrot_dist + hw)
        target_map = visible_carrot(plan, pos, target_map, progress, walls_near, hw)
    lineup_cap = math.inf
    path_heading: float | None = None
    if line_up is not None:
        hw = spec.footprint.half_width + pcfg.obstacle_margin + line_up
        lined = lineup_carrot(plan, pos, progress, obs.world.walls_near, hw, LINEUP_AHEAD, LINEUP_HORIZON)
        if lined is not None:
            target_map = lined
            lineup_cap = LINEUP_SPEED
        car = manoeuvre.update(obs, replace(memory, plan=plan, progress=progress), lined is not None, goal)
        memory = replace(memory, car=car)
        if car.path is not None:
            target_map, path_heading = manoeuvre.carrot(car)
            # LINEUP_SPEED is for lining up on arcs; a searched path was checked in exact geometry,
            # and follow() keeps to the speeds its curvature allows
            lineup_cap = math.inf
    memory = replace(memory, plan=plan, plan_goal=goal, progress=progress)

    # 3. top level: speed cap from the priority policy
    cap, prio = PLANNERS[spec.planner](obs, memory)
    cap = min(cap, lineup_cap)
    memory = replace(memory, priority=prio)
    hold = getattr(prio, "hold", None)
    rejoin = getattr(prio, "rejoin", None)
    if hold is not None:  # standing aside for an oncoming flow (agentd.priority.aside): go to the spot
        target_map = np.array(hold.spot)
    elif rejoin is not None:  # its wait over: back to the lane first, then on along the plan
        target_map = np.array(rejoin[:2])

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
    near = Near.of(pts, pred)
    if hold is not None and hold.reached(pos):
        # there: face the lane (staying in the conflict set, ready for its turn), where it is free
        lane = hold.lane
        face = wrap_angle(math.atan2(lane[1] - pos[1], lane[0] - pos[0]) - th)
        if abs(face) > HOLD_FACE_TOL and abs(own.twist.vx) <= 0.05 and rotation_free(near.pts, spec):
            return rotate_command(obs, face), replace(memory, status="stand-aside")
        return _stop_command(obs), replace(memory, status="stand-aside")

    step = make_way(obs, memory, near, cap, v)
    if step is not None:
        return step
    backing_off = memory.backup_until > obs.t  # a back-off under way finishes first
    if hold is None and rejoin is None and memory.car.path is not None and not backing_off:
        reach = stopping_distance(v, lim.max_decel) + spec.footprint.radius + pcfg.obstacle_margin + 0.5
        still, _ = _robot_points(obs, reach, moving=False, grow=False)
        # the robots after it in σ: their caps hold them back for it, so they count where they are,
        # not where they head (doorway-lab seed 1, trial 3: the first car stopped for the predicted
        # paths of the two cars behind it, about to brake for their stop lines, and lost its turn)
        # and a car counts the robots ahead of it in σ that it follows where they would stop, not
        # where they are or head (:func:`_at_its_stop`). Not the Spot lining up with a door: with
        # it, the mixed doorway 6 lost trial 0 (the Spot touched the wall beside the door)
        first, later = turns_around(memory.priority, own.robot_id)
        leading = frozenset() if spec.can_turn_in_place else _leading(obs, first)
        moving, moving_ahead = _robot_points(obs, reach, moving=True, unpredicted=later, lead=leading)
        pts = (_in_body(p, own.pose) for p in (still, moving, moving_ahead))
        step = manoeuvre.follow(obs, memory, cap, *pts)
        if step is not None:
            return step
    # a holding spot (or the lane point) is a short, exact move beside a wall: face it, then go
    # straight; an arc toward it swings through the exit lane and runs into the jamb
    fov = HOLD_FOV_DEG if hold is not None or rejoin is not None else None
    step, memory = turn_in_place(obs, memory, near, bearing, v, fov)
    if step is not None:
        return step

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
    if path_heading is None:
        path_heading = _path_heading(plan, target_map, progress)
    scored = score(ro, target, dict(spec.weights), path_heading - th)
    best = int(np.argmin(scored.total))
    # the dynamic window: of the arcs the robot can follow from here (its yaw rate ramps, its
    # lateral acceleration is limited), the best; if none of those is free, the best of all (the
    # speed controller brakes for it)
    window = lateral_window(ro.curvature, v, lim, obs.dt)
    # the curvature it is on (1/m): its yaw rate over its speed, or the last one commanded when slow
    kappa = own.twist.omega / v if v > 0.1 else memory.last_curvature
    if pcfg.yaw_slip is not None:
        window &= yaw_window(ro.curvature, v, own.twist.omega, kappa, lim, spec.model, obs.dt, pcfg.yaw_slip)
    in_window = np.where(window, scored.total, np.inf)
    if not window[best] and np.isfinite(in_window).any():
        best = int(np.argmin(in_window))
    min_len = max(0.1, stop_d + 0.05)
    pinned = not math.isfinite(scored.total[best]) or ro.length[best] < min_len
    step, memory, best, pinned = detour(obs, memory, near, ro, scored, best, pinned, v, target)
    if step is not None:
        return step
    memory = end_back_off_early(obs, memory, ro, scored, best, cap)
    step, memory = back_off(obs, memory, near, bearing, pinned)
    if step is not None:
        return step
    if not math.isfinite(scored.total[best]):
        # no arc can be stopped on in time: brake as hard as allowed along an arc that the robot
        # can still follow (braking straight would leave the curve the robot is on, e.g. into a
        # door jamb; swinging to a sharp arc the other way does not follow it either): with
        # planner.brake_arc 'longest' the one with the longest free path, with 'clear' see
        # _clearest_brake_arc (the free paths measured for the bare footprint, one more rollout)
        if pcfg.brake_arc == "clear":
            hard = rollout(
                spec.curvatures, pts, spec.body, 0.0, target, pcfg.max_free_path, pcfg.max_clearance,
                stop_d, predicted=pred,
            )
            c_room = _clearest_brake_arc(ro, hard.free_path, window, stop_d, kappa)
        else:
            room = np.where(window, ro.free_path, -np.inf) if window.any() else ro.free_path
            c_room = float(ro.curvature[int(np.argmax(room))])
        v_b = brake(v, spec, obs.dt)
        return Command(v_b, 0.0, v_b * c_room), replace(memory, status="blocked", last_curvature=c_room)

    c = float(ro.curvature[best])
    v_max = min(lim.max_speed, cap, obs.world.graph.max_speed_near(pos))
    if pcfg.margin_speed is not None:  # slower the deeper the arc runs into the margin band
        clear = float(ro.clearance[best])
        v_max = min(v_max, margin_speed_limit(clear, pcfg.obstacle_margin, pcfg.margin_speed, lim.max_speed))
    if abs(c) > 1e-9:
        v_max = min(v_max, lim.max_omega / abs(c), lateral_speed_limit(c, lim))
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
        return Command(brake(v, spec, obs.dt), 0.0, v_cmd * c), replace(memory, status="settle-yaw")
    return Command(v_cmd, 0.0, v_cmd * c), replace(memory, status="goto", last_curvature=c)


#: m: braking along the clearest arc, free paths this close to the longest count as equal
BRAKE_ROOM_TIE = 1e-3


def _clearest_brake_arc(
    ro: Rollouts, hard_free_path: np.ndarray, window: np.ndarray, stop_d: float, c_now: float
) -> float:
    """Curvature (1/m) to brake along when no arc leaves room to stop (``planner.brake_arc:
    clear``): of the arcs the robot can follow (``window``; all when none), those with the most
    free path for the bare footprint (``hard_free_path``, m, the margin ignored), counted up to
    the stopping distance ``stop_d`` (m); of those, the one with the most clearance; then the one
    nearest ``c_now``, the curvature it is on. The arcs' own free paths stop at the margin band,
    a few centimetres or nothing when the robot is in it, and the longest of those can be a sharp
    turn toward the wall (``longest``; measured in benchmarks/results/brake-arc-e9c2e5b)."""
    room = np.minimum(hard_free_path, stop_d)
    if window.any():
        room = np.where(window, room, -np.inf)
    top = room >= np.max(room) - BRAKE_ROOM_TIE
    clear = np.where(top, ro.clearance, -np.inf)
    return float(ro.curvature[int(np.lexsort((-np.abs(ro.curvature - c_now), clear))[-1])])


SHORTCUT_LEN = 3.0  # m: a new plan's vertices this close to its start (along it, or straight) may be skipped
HOLD_FACE_TOL = math.radians(15.0)  # rad: standing aside, a robot turns to face the lane to this
HOLD_FOV_DEG = 20.0  # deg: going to a holding spot or the lane point, it turns in place beyond this
LINEUP_AHEAD = 1.0  # m: the look-ahead along that segment's axis while lining up
LINEUP_SPEED = 1.0  # m/s: how fast a robot may go while lining up on arcs
LINEUP_HORIZON = 2.5  # m of plan: how far ahead a robot looks for a segment to line up with
TURN_CREEP = 0.3  # m/s: a robot may always go this fast while its yaw rate catches up with an arc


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
        return wrap_angle(away - own.theta)
    return None


def _path_heading(plan: np.ndarray, point: np.ndarray, from_segment: int) -> float:
    """Direction (rad, map frame) of the plan segment nearest ``point`` (at or after ``from_segment``)."""
    if len(plan) < 2:
        return 0.0
    k, _, _ = closest_segment(plan, point, min(from_segment, len(plan) - 2))
    d = plan[k + 1] - plan[k]
    return math.atan2(float(d[1]), float(d[0]))
