"""Stand aside (agentd.priority.aside, used by agentd.agent.decide): a robot that waits at a passage
for a robot coming the other way through it waits beside the mouth, out of the exit lane; and the
gate of ``gated-headway`` closes the lane to every robot behind such a robot.

The geometry is the bundled hallway: a corridor zone x ∈ [−5, 5], |y| ≤ 0.5 between two 3 × 3 m
rooms (x ∈ [5, 8] on the east side), map frame, metres.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from agentd.agent import Memory, Observation, RobotSpec, decide
from agentd.core.config import load_robot_config
from agentd.core.types import Pose, RobotState, Twist
from agentd.priority.aside import (
    HOLD_BACK,
    HOLD_CLEAR,
    HOLD_SPEED,
    HOLD_TOL,
    READY_DIST,
    READY_ROOM,
    READY_TOL,
    entry_of,
    oncoming_ahead,
    spots,
)
from agentd.priority.conflict import Fleet
from agentd.priority.policy import PriorityMemory
from agentd.priority.sigma import Conflict
from agentd.priority.speed import gated_headway
from agentd.sim.runner import RunSpec, _scenario, _world, run_trial

SPEC = RobotSpec("r1", load_robot_config("jackal"))
WORLD = _world("hallway")
CORRIDOR = _scenario("hallway").zones[0]
EAST, WEST = 0.0, math.pi


def fleet_of(poses: list[tuple[float, float, float]]) -> Fleet:
    m = len(poses)
    return Fleet(
        ids=tuple(f"r{i}" for i in range(m)),
        xy=np.array([p[:2] for p in poses], dtype=float),
        heading=np.array([p[2] for p in poses], dtype=float),
        speed=np.zeros(m),
        max_speed=np.full(m, 2.0),
        length=np.full(m, 0.5),
        reversing=np.zeros(m, dtype=bool),
    )


def conflict_of(order: list[int], fleet: Fleet, distance: list[float]) -> Conflict:
    s = np.hypot(fleet.xy[:, 0], fleet.xy[:, 1])  # to the corridor's centre (0, 0)
    m = len(fleet.ids)
    return Conflict("corridor", tuple(order), s, np.exp(-s / 2.0), np.zeros(m, bool), np.array(distance))


# ------------------------------------------------------------------------------ who is oncoming


def test_oncoming_means_ahead_in_sigma_ahead_in_space_and_heading_against() -> None:
    # r0 comes west through the corridor; r1 waits at the east mouth facing west
    fleet = fleet_of([(0.0, 0.0, EAST), (6.0, 0.0, WEST)])
    c = conflict_of([0, 1], fleet, [0.0, 1.0])
    assert oncoming_ahead(c, fleet, 1, WEST)
    assert not oncoming_ahead(c, fleet, 0, EAST)  # r1 comes after r0 in σ: r0 does not wait for it
    # the same robots with r1 first: nobody ahead of r1
    assert not oncoming_ahead(conflict_of([1, 0], fleet, [0.0, 1.0]), fleet, 1, WEST)
    # r0 has passed r1 (it is behind r1 now, driving away): no longer oncoming
    passed = fleet_of([(7.0, 0.5, EAST), (6.0, 0.0, WEST)])
    assert not oncoming_ahead(conflict_of([0, 1], passed, [2.0, 1.0]), passed, 1, WEST)
    # a robot ahead going the same way is a leader, not an oncoming robot
    same = fleet_of([(0.0, 0.0, WEST), (6.0, 0.0, WEST)])
    assert not oncoming_ahead(conflict_of([0, 1], same, [0.0, 1.0]), same, 1, WEST)
    # not a member (it turned away to reach its spot): every member counts as ahead of it in σ
    assert oncoming_ahead(conflict_of([0], fleet, [0.0, 1.0]), fleet, 1, WEST)


# ------------------------------------------------------------------------------ where it waits


def test_entry_is_the_mouth_crossing_with_the_edge_normal_even_if_the_way_cuts_the_corner() -> None:
    here = np.array([6.6, 0.9])
    way = np.array([[6.6, 0.9], [5.8, 0.45], [4.9, 0.1], [4.0, 0.0], [3.0, 0.0]])  # diagonal into it
    got = entry_of(CORRIDOR, way, here, WEST)
    assert got is not None
    point, inward = got
    assert point[0] == pytest.approx(5.0, abs=1e-3) and abs(point[1]) <= 0.5
    assert math.cos(inward - WEST) == pytest.approx(1.0)  # the edge normal, not the diagonal


def test_entry_of_a_robot_inside_steps_back_to_the_edge() -> None:
    got = entry_of(CORRIDOR, np.zeros((0, 2)), np.array([4.6, 0.0]), WEST)
    assert got is not None
    point, inward = got
    assert point == pytest.approx([5.0, 0.0], abs=1e-3)
    assert math.cos(inward - WEST) == pytest.approx(1.0)
    # a way that never enters the zone has no entry
    assert entry_of(CORRIDOR, np.array([[6.5, 0.0], [7.5, 1.0]]), np.array([6.5, 0.0]), EAST) is None


def test_spots_lie_beside_the_exit_lane_and_back_from_the_edge() -> None:
    side = 2 * SPEC.footprint.half_width + HOLD_CLEAR
    got = spots(np.array([5.0, 0.0]), WEST, side)
    assert len(got) == 2 * len(HOLD_BACK)
    for p in got:
        assert abs(p[1]) == pytest.approx(side)  # out of the lane by the two half widths + clearance
    # west is into the corridor, so back from its edge is east: one spot each side per distance
    assert sorted(round(float(p[0]) - 5.0, 6) for p in got) == sorted(b for b in HOLD_BACK for _ in (0, 1))
    assert sorted(np.sign(p[1]) for p in got) == [-1.0] * len(HOLD_BACK) + [1.0] * len(HOLD_BACK)


# ------------------------------------------------------------------------------ the gate


def test_gate_closes_behind_a_follower_of_an_oncoming_robot() -> None:
    # σ r0, r2, r1: r0 comes west through the corridor; r2 and r1 wait to go east, r1 behind r2.
    # r1's predecessor r2 goes its way, but r0, ahead of both in σ, comes at it
    fleet = fleet_of([(2.0, 0.0, WEST), (-7.0, 0.0, EAST), (-6.0, 0.0, EAST)])
    order = [0, 2, 1]
    c = conflict_of(order, fleet, [0.0, 2.0, 1.0])
    cap = gated_headway(c, fleet, 1, 0.3)
    assert gated_headway(c, fleet, 2, 0.3) == pytest.approx(0.0)  # r2, 1 m off: at its stop line
    # outside, 2 m from the zone: held 1 m (the oncoming margin) short of its edge
    assert cap == pytest.approx(math.sqrt(2.0 * 1.0 * (2.0 - 1.0)))


def test_a_robot_inside_behind_an_oncoming_robot_stops() -> None:
    # both committed from opposite ends at once (the 8-robot hallway's start): the later one stops
    fleet = fleet_of([(-4.9, 0.0, EAST), (4.9, 0.0, WEST)])
    c = conflict_of([0, 1], fleet, [0.0, 0.0])
    assert gated_headway(c, fleet, 1, 0.3) == 0.0
    assert gated_headway(c, fleet, 0, 0.3) == pytest.approx(2.0)  # the first turn: its own max speed
    # going the same way, the robot inside behind it goes on (it is committed)
    same = fleet_of([(-4.0, 0.0, EAST), (-4.9, 0.0, EAST)])
    assert gated_headway(conflict_of([0, 1], same, [0.0, 0.0]), same, 1, 0.3) > 0.0


# ------------------------------------------------------------------------------ decide()


def _waiting_at_the_east_mouth(others: list[RobotState]) -> tuple[Observation, Memory]:
    own = RobotState("r1", Pose(5.9, 0.0, WEST), Twist(), SPEC.footprint, 2.0, stamp=0.0)
    obs = Observation(0.0, own, tuple(others), (-6.5, 0.0), SPEC, WORLD)
    return obs, Memory()


def _run(obs: Observation, memory: Memory, cycles: int) -> tuple[Observation, Memory, list[str]]:
    """Drive the robot with decide() for ``cycles`` periods (the others stand still, as observed)."""
    statuses = []
    for _ in range(cycles):
        cmd, memory = decide(obs, memory)
        statuses.append(memory.status)
        p = obs.own.pose
        dt = obs.dt
        th = p.theta + cmd.omega * dt
        x = p.x + cmd.vx * math.cos(p.theta + 0.5 * cmd.omega * dt) * dt
        y = p.y + cmd.vx * math.sin(p.theta + 0.5 * cmd.omega * dt) * dt
        now = obs.t + dt
        own = RobotState("r1", Pose(x, y, th), Twist(cmd.vx, 0.0, cmd.omega), SPEC.footprint, 2.0, stamp=now)
        others = tuple(replace(o, stamp=now) for o in obs.others)
        obs = Observation(obs.t + dt, own, others, obs.goal, obs.spec, obs.world, dt)
    return obs, memory, statuses


def test_a_robot_waiting_for_an_oncoming_robot_moves_out_of_the_exit_lane() -> None:
    # r0 comes east through the corridor, 5 m in, toward r1 waiting at the east mouth facing west
    coming = RobotState("r0", Pose(0.0, 0.0, EAST), Twist(1.0, 0.0, 0.0), SPEC.footprint, 2.0, stamp=0.0)
    obs, memory = _waiting_at_the_east_mouth([coming])
    obs, memory, statuses = _run(obs, memory, 160)  # 4 s
    hold = memory.priority.hold
    assert isinstance(memory.priority, PriorityMemory) and hold is not None
    assert not hold.ready  # r0 is still far from the mouth: no stepping up yet
    lane_clear = SPEC.footprint.half_width * 2 + HOLD_CLEAR - 0.2
    assert abs(obs.own.pose.y) >= lane_clear  # out of the lane r0 comes out along
    assert obs.own.pose.x > 5.0 + SPEC.footprint.radius  # and it never entered the corridor
    assert statuses[-1] == "stand-aside"
    # where it stands it faces the lane, so it stays in the conflict set and keeps its turn
    lane = hold.lane
    assert lane[1] == pytest.approx(0.0, abs=1e-9)  # on the axis ...
    assert lane[0] - 5.0 == pytest.approx(0.5 * (hold.spot[0] - 5.0))  # ... half as far back
    face = math.atan2(lane[1] - obs.own.pose.y, lane[0] - obs.own.pose.x)
    assert abs(math.remainder(face - obs.own.pose.theta, 2 * math.pi)) < math.radians(20.0)
    assert memory.priority.sigma.get("corridor") == 2


def test_as_the_last_oncoming_robot_nears_the_mouth_it_steps_up_beside_it() -> None:
    coming = RobotState("r0", Pose(0.0, 0.0, EAST), Twist(1.0, 0.0, 0.0), SPEC.footprint, 2.0, stamp=0.0)
    obs, memory = _waiting_at_the_east_mouth([coming])
    obs, memory, _ = _run(obs, memory, 160)
    first = memory.priority.hold
    assert first is not None and not first.ready
    # r0 is now 2 m from the mouth (within READY_DIST): about to come out
    near = replace(coming, pose=Pose(5.0 - READY_DIST + 1.0, 0.0, EAST), stamp=obs.t)
    obs = replace(obs, others=(near,))
    obs, memory, statuses = _run(obs, memory, 120)  # 3 s
    hold = memory.priority.hold
    assert hold is not None and hold.ready
    room = SPEC.footprint.radius + SPEC.config.planner.obstacle_margin
    assert hold.spot[0] - 5.0 == pytest.approx(room + READY_ROOM)  # nearer the mouth, clear of the wall
    assert hold.spot[1] == pytest.approx(first.spot[1])  # as far off the axis: still out of the exit lane
    assert hold.lane == first.lane and hold.entry == first.entry
    here = obs.own.pose
    assert math.hypot(here.x - hold.spot[0], here.y - hold.spot[1]) <= READY_TOL
    assert first.spot[0] - hold.spot[0] > HOLD_TOL  # a real step up, more than the spot's tolerance
    assert here.x > 5.0 + SPEC.footprint.radius and statuses[-1] == "stand-aside"
    assert memory.priority.sigma.get("corridor") == 2  # it kept its turn


def _wait_ended() -> tuple[Observation, Memory, tuple[float, float], RobotState]:
    """r1 stood aside for r0 for 4 s; r0 has now come out and driven off east, out of the conflict
    set, and one cycle has run since: the observation, memory, the hold's lane point and r0."""
    coming = RobotState("r0", Pose(0.0, 0.0, EAST), Twist(1.0, 0.0, 0.0), SPEC.footprint, 2.0, stamp=0.0)
    obs, memory = _waiting_at_the_east_mouth([coming])
    obs, memory, _ = _run(obs, memory, 160)
    lane = memory.priority.hold.lane
    gone = RobotState("r0", Pose(7.5, -1.0, EAST), Twist(), SPEC.footprint, 2.0, stamp=obs.t)
    obs, memory, _ = _run(replace(obs, others=(gone,)), memory, 1)
    return obs, memory, lane, gone


def test_when_the_wait_ends_it_heads_for_the_lane_first() -> None:
    obs, memory, lane, _ = _wait_ended()
    assert memory.priority.hold is None
    x, y, until = memory.priority.rejoin
    assert (x, y) == pytest.approx(lane) and until > obs.t
    start = math.hypot(obs.own.pose.x - x, obs.own.pose.y - y)
    obs, memory, _ = _run(obs, memory, 60)
    assert math.hypot(obs.own.pose.x - x, obs.own.pose.y - y) < start  # toward the lane point


def test_with_another_robot_on_the_lane_point_it_goes_on_but_slowly() -> None:
    obs, memory, lane, gone = _wait_ended()  # the leg to the lane point has begun
    until = memory.priority.rejoin[2]
    # a third robot now stands on the lane point: the robot no longer heads there ...
    there = RobotState("r2", Pose(lane[0], lane[1], WEST), Twist(), SPEC.footprint, 2.0, stamp=obs.t)
    obs = replace(obs, others=(gone, there))
    obs, memory, _ = _run(obs, memory, 1)
    assert memory.priority.rejoin is None
    # ... but keeps to the stand-aside speed until the leg's time is over (not at full speed from
    # beside the mouth into the one-lane corridor)
    assert memory.priority.slow_until == pytest.approx(until)
    assert memory.priority.cap <= HOLD_SPEED
    t_left = until - obs.t
    obs, memory, _ = _run(obs, memory, int(t_left / obs.dt) + 2)
    assert obs.t > until and memory.priority.cap > HOLD_SPEED


def test_a_robot_with_no_oncoming_robot_does_not_stand_aside() -> None:
    # the robot ahead in the corridor goes west too: r1 follows it, no standing aside
    leader = RobotState("r0", Pose(3.0, 0.0, WEST), Twist(1.0, 0.0, 0.0), SPEC.footprint, 2.0, stamp=0.0)
    obs, memory = _waiting_at_the_east_mouth([leader])
    _, memory, statuses = _run(obs, memory, 20)
    assert memory.priority.hold is None
    assert "stand-aside" not in statuses


def test_a_robot_does_not_stand_aside_for_one_already_out_of_the_mouth() -> None:
    # doorway-swap 3, trial 22: r1 reaches the east mouth as r0, coming east, has just come out
    # beside it; r0 is still in the conflict set (last cycle's member, within the exit band)
    def hold_with_r0_at(x: float):
        r0 = RobotState("r0", Pose(x, 0.3, EAST), Twist(0.5, 0.0, 0.0), SPEC.footprint, 2.0, stamp=0.0)
        obs, _ = _waiting_at_the_east_mouth([r0])
        prio = PriorityMemory(members={"corridor": frozenset({"r0", "r1"})}, committed={"corridor": ("r0",)})
        _, memory = decide(obs, Memory(priority=prio))
        assert memory.priority.sigma.get("corridor") == 2  # r0's turn first: r1 waits for it
        return memory.priority.hold

    assert hold_with_r0_at(4.9) is not None  # still 0.1 m inside: r1 moves out of its way
    assert hold_with_r0_at(5.05) is None  # out: nothing to stand aside for, r1 waits where it is


# ------------------------------------------------------------------------------ episodes


@pytest.mark.parametrize(("n", "trial"), [(5, 7)])
def test_hallway_trial_where_waiting_robots_boxed_the_oncoming_flow_in(n: int, trial: int) -> None:
    # hallway 5, trial 7 (before: time-out): r2 and r4 wait at the west mouth while r3 and r1 come
    # west through the corridor; standing in front of the mouth they keep r3 from turning out
    # toward its goal, and r1 waits behind it in the corridor
    m, _ = run_trial(RunSpec("hallway", n, trials=25, seed=1), trial)
    assert m["success"] == 1.0
    assert m["collisions"] == 0
