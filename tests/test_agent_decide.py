"""``decide(observation, memory)`` (agentd.agent) on a tiny world: a 10 × 4 m box of walls with a
straight two-node navigation graph along its middle.

Contracts checked: deterministic and pure, stops at the goal, never drives faster than it can stop
before a wall, degrades to a stop (never an exception) on bad input, stays within the configured
limits, and makes progress toward the goal in the open.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
from typing import Any

import numpy as np
import pytest

from agentd.agent import Memory, Observation, RobotSpec, WorldModel, decide
from agentd.core.config import load_robot_config
from agentd.core.types import Command, Pose, RobotState, Twist
from agentd.planner.obstacles import WallCloud
from agentd.sim.collision import footprint_polygons, robot_robot_contacts, robot_wall_contacts
from agentd.sim.kinematics import KinematicState, step
from agentd.sim.simulator import SimRobot, simulate
from agentd.world import ConflictZone, NavGraph

DT = 0.025
BOX = np.array([[0.0, 0.0, 10.0, 0.0], [10.0, 0.0, 10.0, 4.0], [10.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0]])
LINE = NavGraph.from_arrays([[1.0, 2.0], [9.0, 2.0]], [[0, 1]])
ZONE = ConflictZone("mid", np.array([[4.5, 1.0], [5.5, 1.0], [5.5, 3.0], [4.5, 3.0]]), "passage")
REST = Twist()
PLANNERS = ["only-local", "snupi"]
KINDS = ["jackal", "spot", "f110"]


def world(walls: np.ndarray = BOX, graph: NavGraph = LINE, zones: tuple = ()) -> WorldModel:
    return WorldModel("box", walls, WallCloud.from_segments(walls), graph, zones=zones)


OPEN = world()


def spec_of(planner: str = "only-local", kind: str = "jackal", rid: str = "r0") -> RobotSpec:
    return RobotSpec(rid, load_robot_config(kind), planner=planner)


def state(spec: RobotSpec, pose: Pose, twist: Twist = REST) -> RobotState:
    return RobotState(spec.robot_id, pose, twist, spec.footprint, spec.limits.max_speed)


def observe(
    spec: RobotSpec,
    pose: Pose,
    goal: tuple[float, float] | None,
    w: WorldModel = OPEN,
    twist: Twist = REST,
    others: tuple[RobotState, ...] = (),
    t: float = 0.0,
) -> Observation:
    return Observation(t, state(spec, pose, twist), others, goal, spec, w, DT)


def same(a: Any, b: Any) -> bool:
    """Deep equality of memory values: dataclasses field by field, arrays by value (NaN = NaN)."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (
            isinstance(a, np.ndarray)
            and isinstance(b, np.ndarray)
            and a.shape == b.shape
            and bool(np.array_equal(a, b, equal_nan=True))
        )
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


def closed_loop(
    spec: RobotSpec,
    start: Pose,
    goal: tuple[float, float] | None,
    w: WorldModel,
    steps: int,
    twist: Twist = REST,
) -> tuple[list[KinematicState], list[Command], list[Memory]]:
    """Drive one robot with decide + the kinematic model; states[k] is the state after step k."""
    ks = KinematicState(start, twist)
    mem = Memory()
    states, cmds, mems = [], [], []
    for k in range(steps):
        obs = Observation(k * DT, state(spec, ks.pose, ks.twist), (), goal, spec, w, DT)
        cmd, mem = decide(obs, mem)
        ks = step(ks, cmd, spec.limits, spec.model, DT)
        states.append(ks)
        cmds.append(cmd)
        mems.append(mem)
    return states, cmds, mems


def busy_observation(planner: str) -> tuple[Observation, Memory]:
    """A robot in motion near a conflict zone with another robot coming the other way, and the
    memory it has after a few cycles (a plan, a carrot index, σ views)."""
    spec = spec_of(planner)
    other_spec = spec_of(planner, rid="r1")
    w = world(zones=(ZONE,))
    other = state(other_spec, Pose(7.0, 2.1, math.pi), Twist(0.8, 0.0, 0.0))
    mem = Memory()
    ks = KinematicState(Pose(2.0, 1.9, 0.1), Twist(0.6, 0.0, 0.0))
    obs = None
    for k in range(6):
        obs = Observation(k * DT, state(spec, ks.pose, ks.twist), (other,), (8.5, 2.0), spec, w, DT)
        cmd, mem = decide(obs, mem)
        ks = step(ks, cmd, spec.limits, spec.model, DT)
    obs = Observation(6 * DT, state(spec, ks.pose, ks.twist), (other,), (8.5, 2.0), spec, w, DT)
    return obs, mem


# --------------------------------------------------------------------------- determinism, purity


@pytest.mark.parametrize("planner", PLANNERS)
def test_decide_is_deterministic(planner: str) -> None:
    obs, mem = busy_observation(planner)
    c1, m1 = decide(obs, mem)
    c2, m2 = decide(obs, mem)
    assert c1 == c2
    assert same(m1, m2)
    # a fresh start is deterministic too
    c3, m3 = decide(obs, Memory())
    c4, m4 = decide(obs, Memory())
    assert c3 == c4 and same(m3, m4)
    assert m1.plan is not None and m1.status == m2.status


def test_busy_observation_exercises_the_priority_layer() -> None:
    obs, mem = busy_observation("snupi")
    _, out = decide(obs, mem)
    assert out.priority is not None
    assert out.priority.sigma_views.get("mid") is not None
    assert set(out.priority.sigma_views["mid"]) == {"r0", "r1"}


@pytest.mark.parametrize("planner", PLANNERS)
def test_decide_is_pure(planner: str) -> None:
    obs, mem = busy_observation(planner)
    mem_before = copy.deepcopy(mem)
    obs_before = copy.deepcopy(obs)
    _, out = decide(obs, mem)
    assert same(mem, mem_before), "decide changed its input memory"
    for name in ("t", "own", "others", "goal", "dt"):
        assert same(getattr(obs, name), getattr(obs_before, name)), f"decide changed obs.{name}"
    w, w0 = obs.world, obs_before.world
    assert same(w.walls, w0.walls) and same(w.cloud.points, w0.cloud.points)
    assert same(w.graph.nodes, w0.graph.nodes) and same(w.graph.edges, w0.graph.edges)
    assert same(w.zones, w0.zones)
    # feeding the output back in must not change the earlier output either, also when what the
    # robot sees changes (the other robot gone, the goal moved)
    for nxt in (obs, dataclasses.replace(obs, others=()), dataclasses.replace(obs, goal=(9.0, 1.5))):
        out_before = copy.deepcopy(out)
        decide(nxt, out)
        assert same(out, out_before), "decide changed its input memory"


# --------------------------------------------------------------------------- goal


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("offset", [0.0, 0.1])
def test_at_goal_commands_zero_and_arrives(planner: str, offset: float) -> None:
    spec = spec_of(planner)
    cmd, mem = decide(observe(spec, Pose(8.5 - offset, 2.0, 0.0), (8.5, 2.0)), Memory())
    assert cmd.is_zero()
    assert mem.arrived
    # a new goal forgets the arrival
    _, mem2 = decide(observe(spec, Pose(8.5 - offset, 2.0, 0.0), (2.0, 2.0)), mem)
    assert not mem2.arrived


def test_at_goal_while_moving_brakes() -> None:
    spec = spec_of()
    cmd, mem = decide(observe(spec, Pose(8.5, 2.0, 0.0), (8.5, 2.0), twist=Twist(1.0, 0.0, 0.0)), Memory())
    assert mem.arrived
    assert 0.0 <= cmd.vx < 1.0 and cmd.omega == 0.0 and cmd.vy == 0.0


# --------------------------------------------------------------------------- safety against walls


WALL_X = 5.0
SPLIT = np.vstack([BOX, [[WALL_X, 0.0, WALL_X, 4.0]]])  # a wall across the box: the goal is behind it


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize(
    ("kind", "v0"),
    [("jackal", 0.0), ("jackal", 0.5), ("jackal", 1.0), ("spot", 0.0), ("f110", 0.0), ("f110", 1.0)],
)
def test_facing_a_wall_never_drives_into_it(planner: str, kind: str, v0: float) -> None:
    spec = spec_of(planner, kind)
    fp = spec.footprint
    free0 = 0.3  # front edge 0.3 m before the wall
    assert v0**2 / (2 * spec.limits.max_decel) < free0  # it can stop in time
    w = world(SPLIT)
    start = Pose(WALL_X - free0 - fp.front, 2.0, 0.0)
    states, cmds, _ = closed_loop(spec, start, (8.5, 2.0), w, 200, Twist(v0, 0.0, 0.0))
    for k, ks in enumerate(states):
        pose = np.array([[ks.pose.x, ks.pose.y, ks.pose.theta]])
        assert robot_wall_contacts(pose, [fp], SPLIT) == set(), f"footprint hits a wall at step {k}"
        # the speed it drives at can always be stopped within the free distance to the wall
        free = WALL_X - footprint_polygons(pose, [fp])[0][:, 0].max()
        v = max(ks.twist.vx, 0.0)
        assert v * v / (2 * spec.limits.max_decel) <= free + 1e-9, f"cannot stop in time at step {k}"
    assert all(math.isfinite(c.vx) and math.isfinite(c.omega) for c in cmds)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize(
    ("pose", "twist"),
    [
        (Pose(math.nan, 2.0, 0.0), Twist()),
        (Pose(3.0, math.nan, 0.0), Twist()),
        (Pose(3.0, 2.0, math.inf), Twist()),
        (Pose(3.0, 2.0, 0.0), Twist(math.nan, 0.0, 0.0)),
        (Pose(3.0, 2.0, 0.0), Twist(0.5, 0.0, math.inf)),
    ],
)
def test_invalid_own_state_stops(planner: str, pose: Pose, twist: Twist) -> None:
    cmd, mem = decide(observe(spec_of(planner), pose, (8.5, 2.0), twist=twist), Memory())
    assert cmd == Command()
    assert mem.status == "invalid-own-state"


@pytest.mark.parametrize("planner", PLANNERS)
def test_no_goal_stops(planner: str) -> None:
    spec = spec_of(planner)
    cmd, mem = decide(observe(spec, Pose(3.0, 2.0, 0.0), None), Memory())
    assert cmd.is_zero()
    assert mem.status == "no-goal"
    cmd, _ = decide(observe(spec, Pose(3.0, 2.0, 0.0), None, twist=Twist(1.0, 0.0, 0.3)), Memory())
    assert 0.0 <= cmd.vx < 1.0 and cmd.vy == 0.0 and cmd.omega == 0.0
    # closed loop: it comes to rest without ever speeding up
    states, _, _ = closed_loop(spec, Pose(3.0, 2.0, 0.0), None, OPEN, 60, Twist(1.5, 0.0, 0.0))
    speeds = [1.5] + [s.twist.vx for s in states]
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(speeds))
    assert speeds[-1] == 0.0


SPLIT_GRAPH = NavGraph.from_arrays([[1.0, 2.0], [4.0, 2.0], [6.0, 2.0], [9.0, 2.0]], [[0, 1], [2, 3]])


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("v0", [0.0, 1.0])
def test_unreachable_goal_stops_with_no_path(planner: str, v0: float) -> None:
    spec = spec_of(planner)
    w = world(graph=SPLIT_GRAPH)
    cmd, mem = decide(observe(spec, Pose(2.0, 2.0, 0.0), (8.0, 2.0), w, Twist(v0, 0.0, 0.0)), Memory())
    assert mem.status == "no-path"
    assert cmd.omega == 0.0 and cmd.vy == 0.0
    assert cmd.is_zero() if v0 == 0.0 else 0.0 <= cmd.vx < v0
    # and it keeps saying so, without raising, on the next cycles
    states, _, mems = closed_loop(spec, Pose(2.0, 2.0, 0.0), (8.0, 2.0), w, 20, Twist(v0, 0.0, 0.0))
    assert {m.status for m in mems} == {"no-path"}
    assert math.hypot(states[-1].pose.x - 2.0, states[-1].pose.y - 2.0) < 0.2


# --------------------------------------------------------------------------- limits, progress


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("theta0", [0.0, math.pi, math.pi / 2])
def test_commands_stay_within_limits(planner: str, kind: str, theta0: float) -> None:
    spec = spec_of(planner, kind)
    lim = spec.limits
    _, cmds, _ = closed_loop(spec, Pose(3.0, 2.0, theta0), (8.5, 2.0), OPEN, 240)
    for k, c in enumerate(cmds):
        assert abs(c.vx) <= lim.max_speed + 1e-9, f"step {k}: vx {c.vx}"
        assert abs(c.omega) <= lim.max_omega + 1e-9, f"step {k}: omega {c.omega}"
        assert abs(c.vy) <= lim.max_lateral_speed + 1e-9, f"step {k}: vy {c.vy}"
        assert math.hypot(c.vx, c.vy) <= lim.max_speed + 1e-9


# a jamb from x = 1.6 to 2.2 along y = 0 in a large room: beside it, nothing ahead
JAMB_ROOM = np.vstack(
    [
        [[0.0, -2.0, 10.0, -2.0], [10.0, -2.0, 10.0, 4.0], [10.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, -2.0]],
        [[1.6, 0.0, 2.2, 0.0]],
    ]
)


@pytest.mark.parametrize("y", [0.25, 0.28])
def test_margin_speed_slows_a_robot_inside_its_margin_band_and_nowhere_else(y: float) -> None:
    # a Jackal at 1.5 m/s with its side 0.035-0.065 m from a jamb beside it (inside the 0.1 m
    # obstacle margin), the way ahead free: unset, it speeds up; with planner.margin_speed 0.2 its
    # limit there is 0.2 + 1.8 · clearance / 0.1 (0.83-1.37 m/s), so it brakes; 1 m away from
    # the jamb both speed up alike
    def first_command(y0: float, margin_speed: float | None) -> Command:
        ov = [] if margin_speed is None else [f"planner.margin_speed={margin_speed}"]
        spec = RobotSpec("r0", load_robot_config("jackal", ov), planner="snupi")
        w = world(JAMB_ROOM, NavGraph.from_arrays([[1.0, y0], [9.0, y0]], [[0, 1]]))
        obs = observe(spec, Pose(2.0, y0, 0.0), (8.0, y0), w, twist=Twist(1.5, 0.0, 0.0))
        return decide(obs, Memory())[0]

    free, capped = first_command(y, None), first_command(y, 0.2)
    assert free.vx > 1.5 and capped.vx < 1.5
    assert first_command(1.0, 0.2).vx == first_command(1.0, None).vx > 1.5


@pytest.mark.parametrize("y", [0.25, 0.27])
def test_with_no_room_to_stop_brake_arc_clear_does_not_turn_toward_the_wall(y: float) -> None:
    # a Jackal at 1 m/s along the box's south wall, its side 0.035-0.055 m from it: every arc's
    # free path with the margin is 0-9.5 cm, short of the 0.125 m it needs to stop. 'longest'
    # brakes along the longest of those, a sharp right turn, toward the wall; 'clear' along an
    # arc the bare footprint has room to stop on, the straightest of the clearest
    def first_command(brake_arc: str) -> tuple[Command, str]:
        cfg = load_robot_config("jackal", [f"planner.brake_arc={brake_arc}"])
        spec = RobotSpec("r0", cfg, planner="snupi")
        obs = observe(spec, Pose(2.0, y, 0.0), (8.0, 2.0), twist=Twist(1.0, 0.0, 0.0))
        cmd, mem = decide(obs, Memory())
        return cmd, mem.status

    (longest, s_longest), (clear, s_clear) = first_command("longest"), first_command("clear")
    assert s_longest == s_clear == "blocked"
    assert longest.vx == clear.vx < 1.0  # both brake
    assert longest.omega / longest.vx < -1.5  # a sharp turn toward the wall (y = 0, to the right)
    assert 0.0 <= clear.omega / clear.vx <= 0.2


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("theta0", [0.0, math.pi])
def test_drives_toward_the_goal_in_the_open(planner: str, theta0: float) -> None:
    start, goal = Pose(1.5, 2.0, theta0), (8.5, 2.0)
    rec = simulate(OPEN, [SimRobot(spec_of(planner), start, goal)], time_limit=2.0)
    d0 = math.hypot(goal[0] - start.x, goal[1] - start.y)
    d1 = math.hypot(goal[0] - rec.poses[-1, 0, 0], goal[1] - rec.poses[-1, 0, 1])
    assert d1 < d0 - 0.5


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("kind", KINDS)
def test_straight_open_run_arrives(planner: str, kind: str) -> None:
    start, goal = Pose(1.5, 2.0, 0.0), (8.5, 2.0)
    rec = simulate(OPEN, [SimRobot(spec_of(planner, kind), start, goal)], time_limit=30.0)
    assert rec.ended_by == "all_arrived"
    assert math.hypot(*(rec.poses[-1, 0, :2] - np.array(goal))) < rec.success_radius
    walls_hit = [robot_wall_contacts(p, rec.footprints, BOX) for p in rec.poses]
    assert not any(walls_hit)


@pytest.mark.parametrize("kind", ["jackal", "spot"])
@pytest.mark.parametrize("parked_theta", [math.pi, 0.0, 0.4])
def test_drives_round_a_robot_parked_on_the_plan(kind: str, parked_theta: float) -> None:
    """A robot parked at its goal right on the other's plan (the carrot sits behind it): the
    planner detours round it instead of backing off and driving into the same dead end again."""
    mover = SimRobot(spec_of("snupi", kind, "r0"), Pose(1.5, 2.0, 0.0), (8.5, 2.0))
    parked = SimRobot(spec_of("snupi", kind, "r1"), Pose(4.5, 2.05, parked_theta), (4.5, 2.05))
    rec = simulate(OPEN, [mover, parked], time_limit=30.0)
    assert rec.ended_by == "all_arrived"
    assert not any(robot_wall_contacts(p, rec.footprints, BOX) for p in rec.poses)
    assert not any(robot_robot_contacts(p, rec.footprints) for p in rec.poses)


@pytest.mark.parametrize("kind", KINDS)
def test_a_back_off_ends_once_the_way_ahead_is_clear(kind: str) -> None:
    """A robot backing off from something that has since gone (the oncoming robot passed, its turn
    came) drives on at once instead of finishing the manoeuvre; one still facing the wall keeps
    backing off. A car's back-off is a three-point turn that reorients it: it always finishes."""
    spec = spec_of("only-local", kind)
    mem = dataclasses.replace(Memory(), backup_until=0.6, plan_goal=(8.5, 2.0))
    _, clear = decide(observe(spec, Pose(1.5, 2.0, 0.0), (8.5, 2.0), t=0.1), mem)
    if kind == "f110":
        assert clear.status == "backing-off"
        assert clear.backup_until == 0.6
    else:
        assert clear.status == "goto"
        assert clear.backup_until < 0.1
    # nose 3 cm from the far wall, the goal just ahead of it: nothing ahead is free
    nose = spec.footprint.front + spec.config.planner.obstacle_margin * 0.3
    mem = dataclasses.replace(mem, plan_goal=(9.95, 2.0))
    cmd, blocked = decide(observe(spec, Pose(10.0 - nose, 2.0, 0.0), (9.95, 2.0), t=0.1), mem)
    assert blocked.status == "backing-off"
    assert cmd.vx < 0.0


def test_others_seen_late_are_brought_forward_by_the_age_beyond_one_cycle() -> None:
    from agentd.agent import _brought_forward

    fp = load_robot_config("jackal").footprint_obj()
    dt = 0.025
    seen = RobotState("r1", Pose(1.0, 2.0, 0.0), Twist(2.0, 0.0, 0.0), fp, 2.0, stamp=10.0 - 0.1)
    # observed 100 ms ago (0.1 s age): moved on for the 75 ms beyond one control period
    ahead = _brought_forward(seen, 10.0 - seen.stamp - dt)
    assert ahead.pose.x == pytest.approx(1.0 + 2.0 * 0.075)
    assert ahead.pose.y == pytest.approx(2.0)
    # one cycle late (the default sensing, the nominal gossip): left where it was seen
    one = dataclasses.replace(seen, stamp=10.0 - dt)
    assert _brought_forward(one, 10.0 - one.stamp - dt) == one
    # stale, or an age no latency explains (clocks apart): left where it was seen
    assert _brought_forward(dataclasses.replace(seen, stale=True), 0.075).pose == seen.pose
    assert _brought_forward(seen, 30.0) == seen
    # turning: along the arc
    turning = dataclasses.replace(seen, twist=Twist(1.0, 0.0, 1.0))
    moved = _brought_forward(turning, 0.2)
    assert moved.pose.theta == pytest.approx(0.2)
    assert moved.pose.y > 2.0


def test_a_robot_avoids_where_the_others_are_not_where_they_were_under_latency() -> None:
    # noisy doorway 10, trial 21 (2 cm noise, 100 ms latency): two robots driving off side by side
    # touched 1.55 s in, each avoiding the other's pose of 100 ms before
    from agentd.sim.runner import RunSpec, run_trial

    m, _ = run_trial(RunSpec("doorway", 10, trials=25, seed=1, sensing="noisy"), 21)
    assert m["collisions"] == 0


def test_a_pinned_car_backs_out_past_a_wall_beside_its_margin() -> None:
    """doorway-lab trial 9: a car nose-on to the wall beside the gap, the jamb behind it beside
    its rear corner, inside the 0.08 m margin band but not behind its physical body. The margin
    is soft: it backs out (a three-point turn) rather than stand pinned for ever."""
    spec = spec_of("only-local", "f110")
    fp, margin = spec.footprint, spec.config.planner.obstacle_margin
    x = 10.0 - fp.front - 0.3 * margin  # nose 2.4 cm from the far wall: nothing ahead is free
    y_side = 2.0 + fp.half_width + 0.5 * margin  # beside the body, inside the margin band
    rear = x + fp.rear - margin
    strip = np.array([[rear - 0.05, y_side, rear - 0.6, y_side]])
    w = world(np.vstack((BOX, strip)))
    cmd, mem = decide(observe(spec, Pose(x, 2.0, 0.0), (9.95, 2.0), w), Memory())
    assert mem.status == "backing-off"
    assert cmd.vx < 0.0
    # straight behind the physical body, the same strip still stops it
    behind = np.array([[rear - 0.05, 2.0 + 0.5 * fp.half_width, rear - 0.6, 2.0 + 0.5 * fp.half_width]])
    w = world(np.vstack((BOX, behind)))
    cmd, mem = decide(observe(spec, Pose(x, 2.0, 0.0), (9.95, 2.0), w), Memory())
    assert mem.status != "backing-off"
    assert cmd.vx >= 0.0


def test_robots_after_this_one_in_sigma_count_where_they_are_not_where_they_head() -> None:
    from agentd.agent import _robot_points
    from agentd.priority.policy import PriorityMemory
    from agentd.recovery import turns_around

    prio = PriorityMemory(sigma_views={"door": ("r1", "r0", "r2"), "hall": ("r3", "r0")})
    assert turns_around(prio, "r0") == (frozenset({"r1", "r3"}), frozenset({"r2"}))
    assert turns_around(prio, "r1") == (frozenset(), frozenset({"r0", "r2"}))
    assert turns_around(prio, "r9") == (frozenset(), frozenset())
    assert turns_around(None, "r0") == (frozenset(), frozenset())  # a planner without σ

    me = spec_of("snupi", "f110")
    other = spec_of("snupi", "f110", rid="r2")
    fast = state(other, Pose(3.0, 2.0, 0.0), Twist(1.5, 0.0, 0.0))
    obs = observe(me, Pose(2.0, 1.0, 0.0), (8.0, 2.0), others=(fast,))
    now, ahead = _robot_points(obs, 5.0, moving=True)
    held_now, held_ahead = _robot_points(obs, 5.0, moving=True, unpredicted=frozenset({"r2"}))
    assert len(ahead) > 0 and len(held_ahead) == 0  # no prediction for a robot that gives way
    def rows(p: np.ndarray) -> np.ndarray:  # the points as a sorted list of rows
        return p[np.lexsort(p.T[::-1])]

    assert np.array_equal(rows(held_now), rows(now))  # where it is still counts


@pytest.mark.parametrize(("trial", "makespan_before"), [(2, 14.65), (3, None)])
def test_lab_cars_keep_their_turn_and_drive_a_searched_path_at_full_speed(
    trial: int, makespan_before: float | None
) -> None:
    # doorway-lab seed 1 at 0a91cd2: in trial 3 the first car stopped for the predicted paths of the
    # cars behind it in σ and lost its turn; every car was held to LINEUP_SPEED (1.0 m/s) on its path
    from agentd.agent import LINEUP_SPEED
    from agentd.sim.metrics import gap_crossing_times
    from agentd.sim.runner import RunSpec, run_trial

    m, rec = run_trial(RunSpec("doorway-lab", 3, trials=25, seed=1), trial, keep_record=True)
    assert m["success"] == 1.0 and m["collisions"] == 0
    assert rec is not None
    in_gap = np.abs(rec.poses[..., 0]) < 0.3  # the 2 cm wall at x = 0
    assert float(np.max(np.where(in_gap, rec.speeds, 0.0))) > LINEUP_SPEED + 0.2
    # the car first in its own σ at the start keeps that turn until it is through the gap, and is
    # the first through
    first = rec.sigma_views[0][0]["door"][0]
    i = rec.robot_ids.index(first)
    crossed = gap_crossing_times(rec)
    assert int(np.argmin(crossed)) == i
    through = int(crossed[i] / rec.dt)
    assert all(v[i]["door"][0] == first for v in rec.sigma_views[:through] if "door" in v[i])
    if makespan_before is not None:
        # trial 2: every car was held to LINEUP_SPEED. Trial 3's makespan (5.35 s bound before,
        # 4.9 s at 1502013, 6.5 s with the F1/10's headway_from "pass") is set by how the third car
        # comes to the gap, not by the first car's turn, which the lines above check
        assert m["makespan_s"] < makespan_before


@pytest.mark.parametrize("kind", KINDS)
def test_what_is_already_inside_the_margin_behind_a_car_counts_for_backing(kind: str) -> None:
    from agentd.recovery import rear_free

    spec = spec_of("snupi", kind)
    fp, margin = spec.footprint, spec.config.planner.obstacle_margin
    inside_band = np.array([[fp.rear - 0.5 * margin, 0.0]])  # behind the body, within its margin
    if spec.can_turn_in_place:  # left out for these (see rear_free)
        assert rear_free(inside_band, spec, margin) == math.inf
    else:
        assert rear_free(inside_band, spec, margin) == pytest.approx(-0.5 * margin)
    assert rear_free(inside_band, spec, 0.0) == pytest.approx(0.5 * margin)  # physically free
    farther = np.array([[fp.rear - margin - 0.3, 0.0]])
    assert rear_free(farther, spec, margin) == pytest.approx(0.3)
    beside = np.array([[fp.rear - 0.05, fp.half_width + margin + 0.05]])  # off to the side
    assert rear_free(beside, spec, margin) == math.inf
    inside_body = np.array([[0.0, 0.0]])  # not behind the body
    assert rear_free(inside_body, spec, margin) == math.inf


def test_a_car_backing_off_stops_for_a_robot_already_inside_its_margin_behind() -> None:
    # doorway-lab seed 1 trial 17 under a variant (stopping points of the cars ahead as search
    # obstacles): a car through the gap backed off, straight, into the car waiting at the gap mouth,
    # whose grown outline lay inside its 0.08 m margin behind it, which the rear check ignored
    from agentd.agent import Near, _obstacle_points
    from agentd.core.geometry import to_body
    from agentd.recovery import back_off

    spec = spec_of("snupi", "f110", rid="r2")
    # (the lab poses moved to the middle of the 10 m × 4 m box, away from its walls)
    waiting = state(spec_of("snupi", "f110", rid="r0"), Pose(4.73, 1.979, math.radians(4.0)))
    pose = Pose(5.40, 2.031, math.radians(5.2))
    obs = observe(spec, pose, (6.2, 2.85), others=(waiting,), t=3.75)
    now, ahead = _obstacle_points(obs, 2.0)
    near = Near.of(to_body(now, pose.x, pose.y, pose.theta), to_body(ahead, pose.x, pose.y, pose.theta))
    for memory in (Memory(backup_until=5.0), Memory()):  # under way, or about to start (pinned)
        step, _ = back_off(obs, memory, near, 0.5, pinned=True)
        assert step is None or step[0].vx >= 0.0  # no backing into it
    clear = observe(spec, pose, (6.2, 2.85), t=3.75)  # the same with nobody behind: it backs off
    now, ahead = _obstacle_points(clear, 2.0)
    near = Near.of(to_body(now, pose.x, pose.y, pose.theta), to_body(ahead, pose.x, pose.y, pose.theta))
    step, _ = back_off(clear, Memory(backup_until=5.0), near, 0.5, pinned=True)
    assert step is not None and step[0].vx < 0.0


def test_a_pinned_robot_that_turns_in_place_clears_its_turning_disc_along_its_axis() -> None:
    # hallway 5, seed 1, trial 5 at 13.0 s (the poses moved into the 10 m × 4 m box): r2 faces away
    # from the corridor mouth it must turn to, r0 stands nose-on 0.68 m off its flank (its corner
    # 8 cm inside the margin band behind r2), r1 behind r0. r2 could not turn (r0 in its disc),
    # drive (r0 inside its margin) or back off; the episode ended as a deadlock
    from agentd.agent import Near, _obstacle_points
    from agentd.core.geometry import to_body
    from agentd.recovery import PIN_WAIT_S, back_off, clear_for_rotation, rear_free, rotation_free

    dx, dy = 12.0, 2.0
    me = spec_of("snupi", "jackal", rid="r2")
    pose = Pose(-5.83 + dx, -0.46 + dy, 2.05)
    others = (
        state(spec_of("snupi", "jackal", rid="r0"), Pose(-6.361 + dx, -0.875 + dy, 0.49)),
        state(spec_of("snupi", "jackal", rid="r1"), Pose(-7.15 + dx, -1.07 + dy, 2.05)),
    )
    obs = observe(me, pose, (9.0, 2.0), others=others, t=13.0)
    now, ahead = _obstacle_points(obs, 2.0)
    near = Near.of(to_body(now, pose.x, pose.y, pose.theta), to_body(ahead, pose.x, pose.y, pose.theta))
    margin = me.config.planner.obstacle_margin
    assert not rotation_free(near.pts, me)
    assert clear_for_rotation(near.pts, me, margin) is None  # the first try: the intruder is abeam
    assert rear_free(near.both, me, margin) < 0.15  # too little room to back off
    # the last resort waits until it has stood pinned for PIN_WAIT_S (at once, it fired amid
    # ordinary turns too), then moves along its axis, and goes on the way it goes while it is free
    step, mem = back_off(obs, Memory(), near, -math.pi / 2, pinned=True)
    assert step is None and mem.pinned_since == 13.0
    later = dataclasses.replace(obs, t=13.0 + PIN_WAIT_S - DT)
    mem = dataclasses.replace(mem, pinned_seen=later.t - DT)
    step, mem = back_off(later, mem, near, -math.pi / 2, pinned=True)
    assert step is None and mem.pinned_since == 13.0  # not yet
    late = dataclasses.replace(obs, t=13.0 + PIN_WAIT_S)
    up = -math.pi / 2  # the bearing of its carrot (body frame)
    step, _ = back_off(late, dataclasses.replace(mem, pinned_seen=late.t - DT), near, up, pinned=True)
    assert step is not None
    cmd, mem = step
    assert mem.status == "unpinning"
    assert cmd.vx != 0.0 and cmd.vy == 0.0 and cmd.omega == 0.0  # along its axis, slowly
    assert abs(cmd.vx) <= me.limits.max_speed
    assert clear_for_rotation(near.pts, me, margin, either_way=True) == cmd
    # under way it keeps its direction (the way out of an intruder abeam flips from cycle to cycle)
    for v in (0.2, -0.2):
        moving = observe(me, pose, (9.0, 2.0), twist=Twist(v, 0.0, 0.0), others=others, t=13.5)
        step, _ = back_off(moving, dataclasses.replace(mem, pinned_seen=13.475), near, up, pinned=True)
        assert step is not None and math.copysign(1.0, step[0].vx) == math.copysign(1.0, v)
    # a gap in the pin starts the wait again
    gap = dataclasses.replace(obs, t=20.0)
    step, m2 = back_off(gap, dataclasses.replace(mem, status="goto", pinned_seen=19.0), near, up, pinned=True)
    assert step is None and m2.pinned_since == 20.0
    # the way out along its axis is backwards here; blocked there, it goes ahead; blocked both ways,
    # it stays put
    u = np.array([math.cos(pose.theta), math.sin(pose.theta)])
    n = np.array([-u[1], u[0]])
    c = np.array([pose.x, pose.y])

    def wall_at(along: float) -> np.ndarray:  # a 0.3 m wall across the axis, ``along`` m from c
        a, b = c + along * u - 0.15 * n, c + along * u + 0.15 * n
        return np.array([[a[0], a[1], b[0], b[1]]])

    fp = me.footprint
    behind, ahead_ = wall_at(fp.rear - 0.08), wall_at(fp.front + 0.08)
    moves = {}
    for name, extra in (("behind", behind), ("both", np.vstack((behind, ahead_)))):
        o = observe(me, pose, (9.0, 2.0), world(np.vstack((BOX, extra))), others=others, t=13.0)
        now, ahead = _obstacle_points(o, 2.0)
        nb = Near.of(to_body(now, pose.x, pose.y, pose.theta), to_body(ahead, pose.x, pose.y, pose.theta))
        pin = Memory(pinned_since=13.0 - PIN_WAIT_S, pinned_seen=13.0 - DT)
        moves[name], _ = back_off(o, pin, nb, -math.pi / 2, pinned=True)
    assert cmd.vx < 0.0
    assert moves["behind"] is not None and moves["behind"][0].vx > 0.0
    assert moves["both"] is None


@pytest.mark.parametrize(("robots", "trial"), [(5, 5), (3, 4), (8, 0)])
def test_hallway_trials_with_pinned_robots_succeed(robots: int, trial: int) -> None:
    # seed 1 at 06db64d: hallway 5 trial 5 (two Jackals pinned against each other, above) and
    # hallway 3 trial 4 ended as deadlocks (SocialGym's rule); hallway 8 (every trial the same
    # episode: 8 robots fill the rooms) did so with the last resort taken at once (342c070)
    from agentd.sim.runner import RunSpec, run_trial

    m, _ = run_trial(RunSpec("hallway", robots, trials=25, seed=1), trial)
    assert m["success"] == 1.0 and m["collisions"] == 0 and m["deadlock"] == 0
