"""Passing a tight opening: carrot line of sight, clearing room to turn, a car's back-off curve.

Regression tests for the mixed-fleet doorway: a Spot (1.1 m long, 0.15 m to spare each side of the
1 m doorway) that aimed a straight shot at a carrot beyond the door rounded the jamb, ended up
crosswise at the door mouth and then backed off and drove at the jamb for ever.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agentd.agent import Memory, Observation, RobotSpec, decide
from agentd.core.config import load_robot_config
from agentd.core.types import Pose, RobotState, Twist
from agentd.planner.carrot import carrot, segment_clear, visible_carrot
from agentd.recovery import reverse_curvature
from agentd.sim.collision import robot_wall_contacts
from agentd.sim.kinematics import KinematicState, step
from agentd.sim.runner import RunSpec, _world, run_trial

DT = 0.025


def test_visible_carrot_is_pulled_back_behind_a_corner() -> None:
    # a path that turns a corner around a wall block at x ≥ 1, y ≤ 1
    path = np.array([[0.0, 0.0], [0.0, 2.0], [3.0, 2.0]])
    walls = np.array([[1.0 + 0.05 * i, 1.0] for i in range(40)] + [[1.0, 1.0 - 0.05 * i] for i in range(40)])
    p = np.array([0.0, 0.3])
    target, seg = carrot(path, p, 2.5, 0)
    assert not segment_clear(p, target, walls, 0.35)  # the straight shot cuts the corner
    vis = visible_carrot(path, p, target, seg, walls, 0.35)
    assert segment_clear(p, vis, walls, 0.35)
    assert vis[0] < target[0]  # pulled back along the path, toward the corner
    # with nothing in the way the carrot is unchanged
    assert np.array_equal(visible_carrot(path, p, target, seg, np.zeros((0, 2)), 0.35), target)


def test_spot_crosswise_at_the_door_mouth_gets_through() -> None:
    # the pose the Spot used to be stuck in: in front of the 1 m doorway, turned crosswise, too close
    # to the wall to turn in place (run without the simulator's deadlock rule: turning in place for
    # a while is not moving, by SocialGym's rule)
    w = _world("doorway")
    spec = RobotSpec("r0", load_robot_config("spot"))
    goal = (3.0, 0.0)
    ks = KinematicState(Pose(-0.9, 0.13, -1.51), Twist())
    mem = Memory()
    for k in range(round(20.0 / DT)):
        own = RobotState("r0", ks.pose, ks.twist, spec.footprint, spec.limits.max_speed, stamp=k * DT)
        cmd, mem = decide(Observation(k * DT, own, (), goal, spec, w, DT), mem)
        ks = step(ks, cmd, spec.limits, spec.model, DT)
        assert not robot_wall_contacts(
            np.array([[ks.pose.x, ks.pose.y, ks.pose.theta]]), [spec.footprint], w.walls
        )
        if mem.arrived:
            break
    assert mem.arrived, (ks.pose, mem.status)


def test_mixed_doorway_trial_where_the_spot_rounded_the_jamb() -> None:
    # the Spot used to round the jamb into the wall here. Since the dynamic window it no longer
    # touches anything, but it ends up stuck facing the wall beside the door (the car ahead of it
    # blocked the arcs toward the door while it came in at full speed): a known gap, see the README
    m, _ = run_trial(RunSpec("doorway", 3, trials=25, seed=1, kinds=("f110", "jackal", "spot")), 17)
    assert m["collisions"] == 0  # robot-robot and robot-wall contacts


def test_car_backs_off_straight_where_a_curve_would_swing_into_the_jamb() -> None:
    spec = RobotSpec("c0", load_robot_config("f110"))
    c_max = spec.limits.max_curvature
    # in the open the car backs off with the wheels turned
    assert reverse_curvature(np.zeros((0, 2)), spec, 0.08, c_max) == c_max
    # inside a 0.5 m gap (jambs 0.25 m either side of the centreline, along the body), the front
    # would swing into a jamb: back off straight
    xs = np.arange(-0.6, 0.61, 0.05)
    gap = np.concatenate([np.column_stack((xs, np.full_like(xs, s * 0.25))) for s in (-1.0, 1.0)])
    assert reverse_curvature(gap, spec, 0.08, c_max) == 0.0
    assert math.isfinite(reverse_curvature(gap, spec, 0.08, -c_max))


def _spot(line_up: bool) -> RobotSpec:
    cfg = load_robot_config("spot")
    if not line_up:
        cfg = cfg.model_copy(update={"planner": cfg.planner.model_copy(update={"line_up_slack": None})})
    return RobotSpec("r0", cfg)


def test_a_spot_set_to_line_up_searches_its_way_through_the_door() -> None:
    # off the door's axis and heading across it (mixed doorway 3 trial 21: pushed there by the car
    # ahead): with planner.line_up_slack set it searches a path through the gap, as the car does;
    # unset, it has none and steers by the arcs alone
    w = _world("doorway")
    goal = (3.0, 0.0)
    pose = Pose(-1.31, -0.54, 0.38)
    paths = {}
    for line_up in (True, False):
        spec = _spot(line_up)
        own = RobotState("r0", pose, Twist(), spec.footprint, spec.limits.max_speed, stamp=0.0)
        _, mem = decide(Observation(0.0, own, (), goal, spec, w, DT), Memory())
        paths[line_up] = mem.car.path
    assert paths[False] is None
    searched = paths[True]
    assert searched is not None
    # it runs through the opening lined up with it: inside the doorway (|x| < 0.5) its heading is
    # within 0.2 rad of the axis and its base link within 0.1 m of the centre line
    xy, th = searched.poses[:, :2], searched.poses[:, 2]
    inside = np.abs(xy[:, 0]) < 0.5
    assert inside.any()
    assert np.all(np.abs(np.angle(np.exp(1j * th[inside]))) < 0.2)
    assert np.all(np.abs(xy[inside, 1]) < 0.1)


@pytest.mark.parametrize(("robots", "trial"), [(3, 10), (3, 17), (3, 24), (6, 8)])
def test_mixed_fleet_doorway_trials_that_failed_on_arcs_succeed(robots: int, trial: int) -> None:
    # seed 1 at f928aec, F1/10, Jackal and Spot round-robin: the Spot touched the jamb (3: 10; 6: 8)
    # or, pressed against the wall beside the door, stood turning until the deadlock rule fired
    # (3: 17, 24)
    m, _ = run_trial(RunSpec("doorway", robots, trials=25, seed=1, kinds=("f110", "jackal", "spot")), trial)
    assert m["success"] == 1.0 and m["collisions"] == 0 and m["deadlock"] == 0
