"""The car's searched path through a tight gap (agentd.planner.carpath) and how a car drives it
(agentd.manoeuvre), on the paper's lab doorway: a thin wall at x = 0 with a 0.5 m gap, an F1/10
(0.53 × 0.24 m, 0.08 m margin, a 0.6 m turning radius)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from agentd import agent, manoeuvre
from agentd.agent import Memory, Observation, RobotSpec, decide
from agentd.core.config import PlannerConfig, load_robot_config
from agentd.core.types import Footprint, Pose, RobotState, Twist
from agentd.planner.carpath import (
    CURV_SHARES,
    CURV_SLACK,
    CarPath,
    body_discs,
    path_clear,
    plan_car_path,
)
from agentd.planner.obstacles import outline_points
from agentd.sim.metrics import gap_crossing_times
from agentd.sim.runner import RunSpec, _world, run_trial

FRONT, REAR, HW, MARGIN, KMAX = 0.265, -0.265, 0.12, 0.08, 1.68
CAR = Footprint(0.53, 0.24)


@pytest.fixture(scope="module")
def lab_walls() -> np.ndarray:
    w = _world("doorway-lab")
    return w.cloud.near(0.0, 0.0, 10.0)


def _car_outline(x: float, y: float, th: float, grow: float = 0.0) -> np.ndarray:
    o = outline_points(Footprint(CAR.length + 2 * grow, CAR.width + 2 * grow), 0.03)
    c, s = math.cos(th), math.sin(th)
    return np.c_[x + c * o[:, 0] - s * o[:, 1], y + s * o[:, 0] + c * o[:, 1]]


def _inflated_rect_min_dist(path: np.ndarray, pts: np.ndarray) -> float:
    """The least distance (m) from any obstacle point to the car's physical rectangle over the
    path's poses: exact geometry, independent of the search's discs and grid."""
    best = math.inf
    for x, y, th in path[:, :3]:
        c, s = math.cos(th), math.sin(th)
        d = pts - (x, y)
        bx, by = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
        dx = np.maximum(np.maximum(REAR - bx, bx - FRONT), 0.0)
        dy = np.maximum(np.abs(by) - HW, 0.0)
        best = min(best, float(np.min(np.hypot(dx, dy))))
    return best


@settings(max_examples=60, deadline=None)
@given(
    u=st.floats(-1.0, 1.0),
    v=st.floats(-1.0, 1.0),
    margin=st.floats(0.0, 0.2),
    rho=st.floats(0.02, 0.1),
)
def test_the_discs_cover_the_inflated_body_and_little_more(
    u: float, v: float, margin: float, rho: float
) -> None:
    centres = body_discs(FRONT, REAR, HW, margin, rho)
    # any point of the rectangle inflated by the margin (corners included) is in a disc
    px = 0.5 * (FRONT + REAR) + u * (0.5 * (FRONT - REAR) + margin)
    py = v * (HW + margin)
    assert float(np.min(np.hypot(px - centres[:, 0], py - centres[:, 1]))) <= rho + 1e-9
    # and the discs reach at most 0.3·rho beyond it
    assert np.all(centres[:, 0] + rho <= FRONT + margin + 0.3 * rho)
    assert np.all(centres[:, 0] - rho >= REAR - margin - 0.3 * rho)
    assert np.all(np.abs(centres[:, 1]) + rho <= HW + margin + 0.3 * rho)


def test_a_path_from_the_arc_threads_the_gap_and_turns_past_a_parked_car(lab_walls: np.ndarray) -> None:
    # the failure of doorway-lab trial 10 before the search: a car parked at the middle goal (here
    # 5 cm beyond it, its outline grown by the 0.1 m robot margin), the next one bound for the goal
    # beside it must start its turn as soon as its body is through
    parked = _car_outline(1.25, 0.0, 0.0, grow=0.1)
    obstacles = np.vstack((lab_walls, parked))
    path = plan_car_path(
        (-1.54, -0.94, math.radians(31.4)), (1.2, -0.85), 0.15, obstacles, FRONT, REAR, HW, MARGIN, KMAX
    )
    assert path is not None
    poses = path.poses
    assert math.hypot(poses[-1, 0] - 1.2, poses[-1, 1] + 0.85) <= 0.15
    # through the gap, nowhere else across the wall
    cross = np.flatnonzero(np.diff(np.sign(poses[:, 0])) != 0)
    assert cross.size >= 1 and all(abs(poses[i, 1]) < 0.25 for i in cross)
    # the margin kept, in exact geometry (the grid's 2.5 cm cells allowed for)
    assert _inflated_rect_min_dist(poses, obstacles) >= MARGIN - 0.02
    # curvatures within the usable limit, and steering by at most one step between primitives of
    # one gear (the servo's rate)
    shares = np.round(poses[:, 4] / (CURV_SLACK * KMAX), 6)
    assert set(shares) <= set(CURV_SHARES)
    idx = np.searchsorted(CURV_SHARES, shares)
    same_gear = poses[1:, 3] == poses[:-1, 3]
    assert np.all(np.abs(np.diff(idx))[same_gear] <= 1)


def test_a_car_nose_on_to_the_wall_beside_the_gap_backs_up_first(lab_walls: np.ndarray) -> None:
    start = (-0.45, 0.42, 0.0)  # beside the upper jamb, facing the wall: no forward way in
    assert (
        plan_car_path(start, (1.2, 0.0), 0.15, lab_walls, FRONT, REAR, HW, MARGIN, KMAX, reverse=False)
        is None
    )
    path = plan_car_path(start, (1.2, 0.0), 0.15, lab_walls, FRONT, REAR, HW, MARGIN, KMAX)
    assert path is not None
    assert path.gear(0) == -1 and path.cusps >= 1
    assert _inflated_rect_min_dist(path.poses, lab_walls) >= MARGIN - 0.02


def test_no_path_into_a_closed_room(lab_walls: np.ndarray) -> None:
    # the gap closed by a car standing in it: the goal behind the wall is out of reach
    blocker = _car_outline(0.0, 0.0, math.pi / 2, grow=0.1)
    obstacles = np.vstack((lab_walls, blocker))
    assert plan_car_path((-1.5, 0.0, 0.0), (1.2, 0.0), 0.15, obstacles, FRONT, REAR, HW, MARGIN, KMAX) is None


def _synthetic() -> CarPath:
    # 0 → 3 backing along −x, then 3 → 6 forward along +y (a cusp at index 3)
    poses = np.array(
        [
            [0.0, 0.0, 0.0, -1, 0.0],
            [-0.2, 0.0, 0.0, -1, 0.0],
            [-0.4, 0.0, 0.0, -1, 0.0],
            [-0.6, 0.0, 0.0, -1, 0.0],
            [-0.6, 0.2, math.pi / 2, 1, 0.0],
            [-0.6, 0.4, math.pi / 2, 1, 0.0],
            [-0.6, 0.6, math.pi / 2, 1, 0.0],
        ]
    )
    return CarPath(poses, (-0.6, 0.6))


def test_path_stretches_cusps_and_tracking() -> None:
    p = _synthetic()
    assert p.cusps == 1
    assert p.gear(0) == -1 and p.gear(3) == 1
    assert p.segment_end(0) == 3 and p.segment_end(2) == 3 and p.segment_end(3) == 6
    assert p.segment_start(2) == 0 and p.segment_start(4) == 3
    assert p.left(0) == pytest.approx(0.6) and p.left(3) == pytest.approx(0.6)
    # progress never passes the cusp, however near the later stretch the car is
    k, d = p.track(np.array([-0.6, 0.5]), 1)
    assert k == 3 and d == pytest.approx(0.5)
    assert np.allclose(p.carrot(0, 0.3), (-0.4, 0.0)) and np.allclose(p.carrot(1, 5.0), (-0.6, 0.0))


def test_path_clear_sees_a_robot_that_stopped_on_the_path() -> None:
    p = _synthetic()
    assert path_clear(p, 3, np.zeros((0, 2)), FRONT, REAR, HW, MARGIN)
    assert not path_clear(p, 3, _car_outline(-0.6, 0.5, 0.0), FRONT, REAR, HW, MARGIN)
    assert path_clear(p, 3, _car_outline(1.5, 0.5, 0.0), FRONT, REAR, HW, MARGIN)


def test_tracking_steers_back_onto_the_path_in_both_gears() -> None:
    straight = CarPath(np.array([[0.0, 0.0, 0.0, 1, 0.0], [1.0, 0.0, 0.0, 1, 0.0]]), (1.0, 0.0))
    on = manoeuvre.track_curvature(straight, 0, Pose(0.0, 0.0, 0.0), 1, KMAX)
    left_of = manoeuvre.track_curvature(straight, 0, Pose(0.0, 0.1, 0.0), 1, KMAX)
    assert on == 0.0 and left_of < 0.0  # driving forward, a car left of its path turns right
    # backing along a path that runs toward −x (heading 0), 0.1 m left of it: driven backwards on
    # the commanded curvature the car converges onto the path
    back = CarPath(np.array([[0.0, 0.0, 0.0, -1, 0.0], [-1.0, 0.0, 0.0, -1, 0.0]]), (-1.0, 0.0))
    kb = manoeuvre.track_curvature(back, 0, Pose(0.0, 0.1, 0.0), -1, KMAX)
    # steps of 0.05 m back (v < 0, so the heading turns by −0.05·κ per step)
    x, y, th = 0.0, 0.1, 0.0
    for _ in range(40):
        th += -0.05 * kb
        x, y = x - 0.05 * math.cos(th), y - 0.05 * math.sin(th)
        kb = manoeuvre.track_curvature(back, 0, Pose(x, y, th), -1, KMAX)
    assert abs(y) < 0.03
    assert abs(manoeuvre.track_curvature(straight, 0, Pose(0.0, 5.0, 0.0), 1, KMAX)) == KMAX


@pytest.mark.parametrize("trial", [10, 12, 13])
def test_doorway_lab_trials_that_failed_before_the_search_succeed(trial: int) -> None:
    # at 1d0c3d9 trials 10 and 12 timed out (a car trapped beside the parked ones after the gap)
    # and 13 ended by the deadlock rule (the first car across the gap's axis at 60°)
    m, _ = run_trial(RunSpec("doorway-lab", 3, trials=25, seed=1), trial)
    assert m["success"] == 1.0 and m["collisions"] == 0.0


def _car_at_start_with_a_path(keep_path_margin: float | None) -> tuple[Observation, Memory]:
    """An F1/10 on the lab doorway's axis 1.6 m before the gap, bound straight through it, after
    its first cycle (which searched its path)."""
    cfg = load_robot_config("f110")
    planner = cfg.planner.model_copy(update={"keep_path_margin": keep_path_margin})
    cfg = cfg.model_copy(update={"planner": planner})
    spec = RobotSpec("r0", cfg)
    w = _world("doorway-lab")
    own = RobotState("r0", Pose(-1.6, 0.0, 0.0), Twist(), spec.footprint, spec.limits.max_speed, stamp=0.0)
    obs = Observation(0.0, own, (), (1.2, 0.0), spec, w, 0.025)
    _, mem = decide(obs, Memory())
    assert mem.car.path is not None
    return obs, mem


def test_the_f110_keeps_its_path_past_the_robot_margin() -> None:
    assert load_robot_config("f110").planner.keep_path_margin == 0.0
    assert load_robot_config("f110-vesc").planner.keep_path_margin == 0.0
    assert load_robot_config("spot").planner.keep_path_margin is None  # the robot margin
    assert load_robot_config("jackal").planner.keep_path_margin is None
    with pytest.raises(ValidationError):
        PlannerConfig(keep_path_margin=-0.1)


@pytest.mark.parametrize(
    ("side", "keep_path_margin", "kept"), [(0.36, 0.0, True), (0.28, 0.0, False), (0.36, None, False)]
)
def test_a_kept_path_is_dropped_for_a_robot_that_stopped_on_it_not_beside_it(
    side: float, keep_path_margin: float | None, kept: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    # another car stops beside the path, parallel to it, after the search. At 0.36 m between
    # centre lines its bare outline is 0.12 m from the car's side: inside the robot margin the
    # search keeps (0.08 + 0.1 m), outside the obstacle margin (0.08 m). With the F1/10's
    # keep_path_margin 0 the path is kept, and the arcs keep the margin as a band while the car
    # drives by (seed 1 trial 1 at 592889f: the car braked from 1.5 m/s and backed up 1.1 m for a
    # car waiting at its stop line); unset (the robot margin) the car searches again. At 0.28 m
    # the outline is 0.04 m off the car's side, within the obstacle margin: it searches again.
    obs, mem = _car_at_start_with_a_path(keep_path_margin)
    path = mem.car.path
    assert np.allclose(path.poses[:8, 1], 0.0, atol=0.02)  # straight along the axis for 1.4 m
    searched = []
    search = manoeuvre.plan_car_path
    monkeypatch.setattr(manoeuvre, "plan_car_path", lambda *a, **kw: searched.append(1) or search(*a, **kw))
    spec = obs.spec
    other = RobotState("r1", Pose(-1.0, side, 0.0), Twist(), CAR, spec.limits.max_speed, stamp=0.3)
    later = Observation(0.3, replace(obs.own, stamp=0.3), (other,), obs.goal, spec, obs.world, 0.025)
    car = manoeuvre.update(later, mem, True, obs.goal)
    assert car.checked_at == 0.3  # re-checked at this cycle
    assert (not searched) is kept
    if kept:
        assert car.path is path


@pytest.mark.parametrize("trial", [1, 23])
def test_lab_cars_reach_the_gap_without_backing_up(trial: int) -> None:
    # at 592889f, trial 1's second car braked from 1.5 m/s 0.6 m before the gap and backed up for
    # 1.1 s (a car waiting at its stop line grazed its path with the robot margin); with that
    # alone mended, trial 23's last car re-checked its path exactly against the jamb, came out a
    # centimetre short of the margin the search's grid had kept, searched again at full speed
    # 0.5 m before the gap and stalled in it, backing and filling until the trial failed
    m, rec = run_trial(RunSpec("doorway-lab", 3, trials=25, seed=1), trial, keep_record=True)
    assert m["success"] == 1.0 and m["collisions"] == 0.0
    crossed = gap_crossing_times(rec)
    assert np.all(np.isfinite(crossed))
    poses = rec.poses
    step = np.diff(poses[:, :, :2], axis=0)
    forward = step[..., 0] * np.cos(poses[:-1, :, 2]) + step[..., 1] * np.sin(poses[:-1, :, 2])
    t = np.arange(len(forward)) * rec.dt
    for i in range(len(rec.robot_ids)):
        before = t < crossed[i]
        assert not np.any(forward[before, i] < -1e-4), rec.robot_ids[i]


def _lab_car(rid: str, x: float, y: float, th: float, v: float, stamp: float = 0.0) -> RobotState:
    return RobotState(rid, Pose(x, y, th), Twist(v, 0.0, 0.0), CAR, 1.5, stamp=stamp)


def test_a_car_follows_only_robots_ahead_of_it_in_sigma_that_drive_away_from_it() -> None:
    spec = RobotSpec("r0", load_robot_config("f110"))
    w = _world("doorway-lab")
    own = _lab_car("r0", -1.6, 0.0, 0.0, 1.5)
    others = (
        _lab_car("away", -0.9, 0.1, -0.3, 1.5),  # in front, driving on across its bow: followed
        _lab_car("still", -0.9, -0.4, 0.0, 0.0),  # in front, standing
        _lab_car("toward", -0.5, 0.3, math.pi, 1.0),  # in front, coming toward it
        _lab_car("behind", -2.3, 0.0, 0.0, 1.0),  # driving the same way, but behind it
        _lab_car("later", -0.9, 0.5, 0.0, 1.5),  # in front and driving away, but after it in σ
    )
    obs = Observation(0.0, own, others, (1.2, 0.0), spec, w, 0.025)
    first = frozenset({"away", "still", "toward", "behind"})
    assert agent._leading(obs, first) == {"away"}
    # where it would stop braking at planner.lead_decel (6 m/s²): v²/(2a) = 1.5² / 12 = 0.1875 m on
    # along its velocity
    assert spec.config.planner.lead_decel == 6.0
    at = agent._at_its_stop(others[0], 6.0)
    d = 1.5**2 / (2 * 6.0)
    assert (at.pose.x, at.pose.y) == pytest.approx((-0.9 + d * math.cos(-0.3), 0.1 + d * math.sin(-0.3)))
    assert at.pose.theta == others[0].pose.theta and at.twist == others[0].twist
    assert agent._at_its_stop(others[1], 6.0) is others[1]  # a robot standing is where it stops


def test_a_car_keeps_off_where_the_robot_it_follows_would_stop_at_the_configured_braking() -> None:
    # planner.lead_decel is what a car assumes of the robot it follows: at half the braking, the
    # robot ahead would stop twice as far on, and the car keeps off a point twice as far ahead
    w = _world("doorway-lab")
    own = _lab_car("r0", -1.6, 0.0, 0.0, 1.5)
    lead = _lab_car("away", -0.9, 0.0, 0.0, 1.5)
    xs = {}
    for decel in (6.0, 3.0):
        cfg = load_robot_config("f110", [f"planner.lead_decel={decel}"])
        obs = Observation(0.0, own, (lead,), (1.2, 0.0), RobotSpec("r0", cfg), w, 0.025)
        now, ahead = agent._robot_points(obs, 3.0, moving=True, grow=False, lead=frozenset({"away"}))
        assert len(ahead) == 0  # counted where it would stop only, not also where it heads
        xs[decel] = float(now[:, 0].max()) - (-0.9 + 0.5 * CAR.length)  # the front's shift (m)
    assert xs[6.0] == pytest.approx(1.5**2 / 12, abs=0.02)
    assert xs[3.0] == pytest.approx(1.5**2 / 6, abs=0.02)
    with pytest.raises(ValidationError):
        PlannerConfig(lead_decel=0.0)


def test_a_car_follows_the_car_ahead_through_the_gap_without_stopping() -> None:
    # lab doorway, seed 1, trial 5: let in early (gate_release "predicted"), the second car still
    # stood 0.8 m before the gap at 1.35 s while the first drove through it, because it kept off
    # where the first car was, as from a wall (and off where it would be 0.3 and 0.6 s on, in
    # the gap); at 38f67a2 ("passed") it slowed to 0.12 m/s at its stop line. Keeping off where
    # the first car would stop, it rolls on behind it: once it has set off (0.5 m/s), at 0.3 m/s
    # or more until it has crossed. With the approach gain (2d95c23) it waits at the start
    # instead, and crosses at full speed (1.38 m/s at 651b432), 0.59 s after the first
    m, rec = run_trial(RunSpec("doorway-lab", 3, trials=25, seed=1), 5, keep_record=True)
    assert m["success"] == 1.0 and m["collisions"] == 0.0
    crossed = gap_crossing_times(rec)
    second = int(np.argsort(crossed)[1])
    t = np.arange(rec.speeds.shape[0]) * rec.dt
    v = rec.speeds[:, second]
    set_off = int(np.flatnonzero(v >= 0.5)[0])
    rolling = (t >= t[set_off]) & (t <= crossed[second])
    assert float(np.min(v[rolling])) > 0.3
    assert v[round(crossed[second] / rec.dt)] > 1.45
    # 1.90 − 1.31 s; 1.96 − 1.31 s at 651b432, 2.22 − 1.31 s at 38f67a2
    assert np.sort(crossed)[1] - np.sort(crossed)[0] < 0.62
