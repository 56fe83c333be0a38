"""A car's (or Spot's) manoeuvre through a tight gap: when to search a path, and how to drive it.

A robot that cannot turn in place (:attr:`agentd.agent.RobotSpec.can_turn_in_place` false: the
F1/10), and a long one that can but is set to line up (``planner.line_up_slack``: Spot, 1.1 m in a
1 m door, which turns in place only where its 0.6 m turning disc is clear of the jambs), steer by
the local planner's arcs everywhere except near a gap it passes with little room to spare (a
*tight* plan segment, :func:`agentd.planner.carrot.lineup_carrot`). There a single arc
ahead does not show the way in: the car must swing wide to enter lined up, back up where it came
too close, and start its turn the moment its body is through, beside the cars already parked
behind the gap. So it searches a curvature-bounded path, forward and backing
(:func:`agentd.planner.carpath.plan_car_path`), and drives that instead:

* :func:`update` keeps, re-checks, searches anew or drops the path (:class:`CarPathState`);
* :func:`follow` drives it: path tracking for the curvature (:func:`track_curvature`), the 1-D
  speed controller for the speed, stopping at every cusp to change gear, with the arc it will
  drive checked against the walls and the other robots every cycle.

Both are pure: what they need arrives in the observation and the memory. Units: metres, seconds,
radians; poses in the map frame, obstacle points in the body frame where said.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from agentd.core.geometry import sample_segments, to_body, wrap_angle
from agentd.core.types import Command, Pose, RobotState
from agentd.planner.arcs import Body, rollout
from agentd.planner.carpath import RES, CarPath, path_clear, plan_car_path
from agentd.planner.carrot import closest_segment, point_along
from agentd.planner.obstacles import robots_points
from agentd.planner.speed import stopping_distance, time_optimal_speed
from agentd.planner.window import lateral_speed_limit
from agentd.recovery import backup_speed, brake

if TYPE_CHECKING:
    from agentd.agent import Memory, Observation

REACH = 4.0  # m of plan: how far a searched path reaches (the goal if nearer)
POINT_TOL = 0.3  # m: how near a path must come to a goal that is only a point on the plan
DEVIATION = 0.2  # m: a car farther than this from its path searches again
HEADING = math.radians(30.0)  # rad: ... or turned farther than this from it
RECHECK_S = 0.25  # s: how often the path is checked against robots that stopped since (and the
#                   shortest time between two searches)
STILL = 0.05  # m/s: other robots slower than this are obstacles of the search
CUSP_REACHED = 0.05  # m: a car this near the end of a one-gear stretch changes gear
CUSP_STOPPED = 0.2  # m: ... and one stopped this near it, once it has moved along the stretch
CONTACT = 0.02  # m: what a car driving its path keeps off the walls at the least
MIN_FREE = 0.1  # m: less free arc than this ahead (behind, backing) and the car is pinned
PINNED_WALL_S = 0.1  # s: pinned this long by a wall or a robot standing still: search again
PINNED_ROBOT_S = 0.5  # s: pinned this long by a moving robot: search again
LOOKAHEAD = 0.4  # m: the carrot a searched path gives the arcs' critics
TRACK_KY = 9.0  # 1/m²: path tracking gain on the lateral offset
TRACK_KTH = 6.0  # 1/m: ... and on the heading error (2·√TRACK_KY: critically damped)


@dataclass(frozen=True)
class CarPathState:
    """What a car remembers of its manoeuvre: the ``path`` (None: none), its progress ``k`` on it
    (the index of the pose reached), when it was last searched or checked (``checked_at``, s),
    since when the car has stood pinned on it (``pinned_at``, s), and whether it has searched to
    its goal (``final``: it then searches on, whenever it has no path, until it arrives)."""

    path: CarPath | None = None
    k: int = 0
    checked_at: float = -math.inf
    pinned_at: float = -math.inf
    final: bool = False


def _still_robots(obs: Observation, reach: float) -> list[RobotState]:
    """The other robots standing still (slower than ``STILL``) within ``reach`` m."""
    own = obs.own.pose
    return [
        o
        for o in obs.others
        if o.twist.speed < STILL and math.hypot(o.pose.x - own.x, o.pose.y - own.y) < reach
    ]


def search_obstacles(obs: Observation) -> np.ndarray:
    """What a search avoids (map frame, m): the walls within reach, sampled every half grid cell
    (the map's point cloud is too sparse for the search's 5 cm discs), and the outlines of the
    robots standing still (slower than ``STILL``), grown by the robot margin."""
    own = obs.own.pose
    pcfg = obs.spec.config.planner
    reach = REACH + 2.0
    walls = obs.world.walls
    if len(walls):
        lo = np.minimum(walls[:, 0:2], walls[:, 2:4])
        hi = np.maximum(walls[:, 0:2], walls[:, 2:4])
        pos = np.array([own.x, own.y])
        near = np.all((lo <= pos + reach) & (hi >= pos - reach), axis=1)
        obstacles = sample_segments(walls[near], 0.5 * RES)
    else:
        obstacles = np.zeros((0, 2))
    still = _still_robots(obs, reach)
    if still:
        pts, _ = robots_points(still, pcfg.point_spacing, 0.0, inflate=pcfg.robot_margin)
        obstacles = np.concatenate((obstacles, pts))
    return obstacles


def recheck_obstacles(obs: Observation) -> np.ndarray:
    """What a kept path is re-checked against (map frame, m): the outlines of the robots standing
    still, grown by ``planner.keep_path_margin`` (unset: the robot margin, as the search), and no
    walls.

    The walls are not re-checked: they have not moved since the search, which kept its margin
    from them on its grid; re-checked exactly, a path the grid passed can come out a centimetre
    short at a jamb, and the car searched again at full speed 0.5 m before a 0.5 m gap, found a
    path with cusps and stalled in the gap (doorway-lab, seed 1, trial 23, once the margin below
    was set). A ``keep_path_margin`` under the robot margin is a hysteresis band: the search
    keeps the robot margin, a kept path is dropped only for a robot that stopped nearer. The
    F1/10 sets 0: a car waiting at its stop line beside the path, its margin grazing the rear of
    another car's body as it drove by, made that car brake from 1.5 m/s and back up (seed 1,
    trial 1). :func:`follow` still checks every cycle's arc against the walls and the robots,
    standing (with the robot margin as a band it may not go deeper into) and moving."""
    still = _still_robots(obs, REACH + 2.0)
    if not still:
        return np.zeros((0, 2))
    pcfg = obs.spec.config.planner
    grow = pcfg.robot_margin if pcfg.keep_path_margin is None else pcfg.keep_path_margin
    pts, _ = robots_points(still, pcfg.point_spacing, 0.0, inflate=grow)
    return pts


def update(obs: Observation, memory: Memory, near_gap: bool, goal: tuple[float, float]) -> CarPathState:
    """The car's manoeuvre state for this cycle: its path kept (progress updated), searched anew,
    or dropped.

    A car searches when a tight gap is near on its plan (``near_gap``), to the goal (m, map frame)
    if that lies within ``REACH`` m of plan, else to the plan's point that far on. It keeps the
    path while it stays on it (``DEVIATION``, ``HEADING``) and clear of the robots that have
    stopped since (:func:`recheck_obstacles`; checked every ``RECHECK_S``); it searches again
    when it strays, when the path is used up, blocked or dropped by :func:`follow`, and, once it
    has searched to its goal, whenever it has none until it arrives. A failed search leaves the
    lineup carrot and the arcs in charge until the next try."""
    car: CarPathState = memory.car
    own = obs.own.pose
    pos = np.array([own.x, own.y])
    path, k = car.path, car.k
    if path is not None:
        k, off = path.track(pos, k)
        end = path.segment_end(k)
        to_cusp = float(np.hypot(*(path.poses[end, :2] - pos)))
        stopped = abs(obs.own.twist.vx) < 0.02
        started = k > path.segment_start(k)
        at_cusp = k == end or to_cusp < CUSP_REACHED or (stopped and started and to_cusp < CUSP_STOPPED)
        if end < len(path.poses) - 1 and at_cusp:
            k = end  # on to the next stretch, in the other gear
        turned = abs(wrap_angle(float(path.poses[k, 2]) - own.theta))
        if off > DEVIATION or turned > HEADING or k >= len(path.poses) - 1:
            path, k = None, 0
    if path is None and not near_gap and not car.final:
        return replace(car, path=None, k=0)
    due = obs.t - car.checked_at >= RECHECK_S
    if not due and (path is not None or car.path is None):
        return replace(car, path=path, k=k)
    spec, pcfg = obs.spec, obs.spec.config.planner
    fp = spec.footprint
    if path is not None and path_clear(
        path, k, recheck_obstacles(obs), fp.front, fp.rear, fp.half_width, pcfg.obstacle_margin
    ):
        return replace(car, path=path, k=k, checked_at=obs.t)
    obstacles = search_obstacles(obs)
    plan = memory.plan
    assert plan is not None
    _, proj, _ = closest_segment(plan, pos, min(memory.progress, max(len(plan) - 2, 0)))
    rest = np.vstack((proj[None, :], plan[memory.progress + 1 :]))
    final = float(np.sum(np.hypot(*np.diff(rest, axis=0).T))) <= REACH
    if final:
        target, tol = goal, pcfg.goal_tolerance
    else:
        q = point_along(rest, REACH)
        target, tol = (float(q[0]), float(q[1])), POINT_TOL
    vx = obs.own.twist.vx
    found = plan_car_path(
        (own.x, own.y, own.theta),
        target,
        tol,
        obstacles,
        fp.front,
        fp.rear,
        fp.half_width,
        pcfg.obstacle_margin,
        spec.limits.max_curvature,
        start_curvature=obs.own.twist.omega / vx if abs(vx) > 0.1 else memory.last_curvature,
        start_gear=-1 if vx < -0.05 else 1,
    )
    final = final or car.final
    if found is None:
        return replace(car, path=path, k=k, checked_at=obs.t, final=final)
    return replace(car, path=found, k=0, checked_at=obs.t, final=final)


def carrot(car: CarPathState) -> tuple[np.ndarray, float]:
    """The carrot (x, y, m, map frame) ``LOOKAHEAD`` m on along the car's path and the path's
    heading (rad) there: what the arcs' critics score while the car drives its path."""
    path, k = car.path, car.k
    assert path is not None
    target = path.carrot(k, LOOKAHEAD)
    j = min(path.segment_end(k), k + int(np.argmin(np.hypot(*(path.poses[k:, :2] - target).T))))
    return target, float(path.poses[j, 2])


def track_curvature(path: CarPath, k: int, pose: Pose, gear: int, max_curvature: float) -> float:
    """The curvature (1/m) that keeps a car on ``path``: the path's own curvature out of pose
    ``k``, corrected for the car's lateral offset e_y (m) and heading error e_θ (rad) from that
    pose, κ = κ_ref − TRACK_KY·e_y − TRACK_KTH·sin e_θ (critically damped in distance driven),
    within ±``max_curvature``. Backing is the same law in the frame turned by π, where the lateral
    offset and the curvature change sign."""
    ref, th_ref, k_ref = path.reference(k)
    dx, dy = pose.x - float(ref[0]), pose.y - float(ref[1])
    e_y = -math.sin(th_ref) * dx + math.cos(th_ref) * dy
    e_th = wrap_angle(pose.theta - th_ref)
    if gear > 0:
        curv = k_ref - TRACK_KY * e_y - TRACK_KTH * math.sin(e_th)
    else:  # frame turned by π: heading θ + π, offset −e_y, curvature −κ (and the same e_θ)
        curv = -(-k_ref - TRACK_KY * (-e_y) - TRACK_KTH * math.sin(e_th))
    return float(np.clip(curv, -max_curvature, max_curvature))


def follow(
    obs: Observation,
    memory: Memory,
    cap: float,
    still: np.ndarray,
    moving: np.ndarray,
    moving_ahead: np.ndarray,
) -> tuple[Command, Memory] | None:
    """Drive the car's path this cycle, or None when it has none.

    The curvature is :func:`track_curvature`'s, within what the steering reaches in one period.
    The speed is the 1-D controller's for the free length of that arc, under the speed cap ``cap``
    (m/s, from σ), the car's limits (backing: ``recovery.backup_speed``) and the path's cusps,
    where it stops to change gear. The arc is checked (body frame points) against the walls for
    contact only (the search kept the margin: tracking errors must not pin the car on it),
    against the robots standing still (``still``, bare outlines) with the robot margin as a soft
    band (the car may move along it or out, never deeper in), and against the ``moving`` robots
    (grown by the robot margin; ``moving_ahead`` where they are predicted to be, which leaves out
    the robots after this one in σ), which the search did not see, with the obstacle margin too.
    A car with less than ``MIN_FREE`` m free does not creep on; pinned so for ``PINNED_WALL_S``
    (by a wall or a robot standing still) or ``PINNED_ROBOT_S`` (a moving robot) it drops the
    path and searches again."""
    car: CarPathState = memory.car
    path, k = car.path, car.k
    if path is None:
        return None
    spec, pcfg, lim = obs.spec, obs.spec.config.planner, obs.spec.limits
    own = obs.own
    pose = own.pose
    gear = path.gear(k)
    v = abs(own.twist.vx)
    if gear * own.twist.vx < -0.05:  # at a cusp, still rolling the other way: stop first
        return Command(-math.copysign(brake(v, spec, obs.dt), gear), 0.0, 0.0), replace(
            memory, status="car-cusp"
        )
    curv = track_curvature(path, k, pose, gear, lim.max_curvature)
    now_c = own.twist.omega / own.twist.vx if abs(own.twist.vx) > 0.05 else memory.last_curvature
    turn = lim.max_curvature_rate * obs.dt
    curv = float(np.clip(curv, now_c - turn, now_c + turn))
    stop_d = stopping_distance(v, lim.max_decel)
    reach = stop_d + spec.footprint.radius + pcfg.obstacle_margin + MIN_FREE + 0.2
    walls = obs.world.cloud.near(pose.x, pose.y, reach)
    walls = to_body(walls, pose.x, pose.y, pose.theta) if len(walls) else np.zeros((0, 2))
    target = to_body(path.carrot(k, LOOKAHEAD)[None, :], pose.x, pose.y, pose.theta)[0]
    body = spec.body
    if gear < 0:  # backing is driving forward in the frame mirrored front to back
        flip = np.array([-1.0, 1.0])
        walls, still, moving, moving_ahead, target = (
            p * flip for p in (walls, still, moving, moving_ahead, target)
        )
        body = Body(-body.rear, -body.front, body.half_width)
    arc = np.array([curv])

    def free(pts: np.ndarray, margin: float, ahead: np.ndarray | None = None) -> float:
        ro = rollout(
            arc, pts, body, margin, target, pcfg.max_free_path, pcfg.max_clearance, stop_d, predicted=ahead
        )
        return float(ro.length[0])

    by_walls = min(free(walls, CONTACT), free(still, pcfg.robot_margin))
    by_robots = free(moving, pcfg.obstacle_margin)
    room = min(by_walls, free(moving, pcfg.obstacle_margin, moving_ahead))
    left = path.left(k)
    last = path.segment_end(k) >= len(path.poses) - 1
    # stop at a cusp, and at the end of a path searched to the goal; drive on past the end of one
    # searched to a point of the plan (the next search takes over there)
    dist = room if last and path.goal != memory.plan_goal else min(room, left)
    v_top = min(
        lim.max_speed if gear > 0 else backup_speed(lim),
        cap,
        obs.world.graph.max_speed_near(np.array([pose.x, pose.y])),
    )
    if abs(curv) > 1e-9:
        v_top = min(v_top, lim.max_omega / abs(curv), lateral_speed_limit(curv, lim))
    v_cmd = time_optimal_speed(v, dist, v_top, lim.max_accel, lim.max_decel, obs.dt)
    if room < MIN_FREE:  # no creeping up on what is in the way: stand, and wait or search again
        v_cmd = brake(v, spec, obs.dt)
    pinned_at = car.pinned_at
    if v_cmd <= 0.01 and v <= 0.05 and cap > 0.0 and min(by_walls, by_robots) < MIN_FREE:
        pinned_at = obs.t if not math.isfinite(pinned_at) else pinned_at
        if obs.t - pinned_at >= (PINNED_WALL_S if by_walls < MIN_FREE else PINNED_ROBOT_S):
            dropped = replace(car, path=None, k=0, pinned_at=-math.inf, checked_at=-math.inf)
            return Command(), replace(memory, car=dropped, status="car-path-pinned")
    else:
        pinned_at = -math.inf
    status = "car-path" if gear > 0 else "car-reverse"
    return Command(gear * v_cmd, 0.0, gear * v_cmd * curv), replace(
        memory, car=replace(car, pinned_at=pinned_at), status=status, last_curvature=curv
    )
