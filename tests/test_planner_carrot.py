from __future__ import annotations

import math

import numpy as np
import pytest

from agentd.planner.carrot import carrot, closest_segment, lineup_carrot, point_along, shortcut_start

PATH = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])


def test_carrot_on_first_segment() -> None:
    c, seg = carrot(PATH, np.array([1.0, 0.0]), 2.0)
    assert seg == 0
    assert c == pytest.approx([3.0, 0.0])


def test_carrot_around_corner() -> None:
    c, seg = carrot(PATH, np.array([3.5, 0.0]), 2.0)
    # circle of radius 2 around (3.5, 0) meets x = 4 at y = sqrt(4 − 0.25)
    assert seg == 0
    assert c == pytest.approx([4.0, math.sqrt(4 - 0.25)])


def test_carrot_is_goal_when_near() -> None:
    c, _ = carrot(PATH, np.array([4.0, 3.0]), 2.0)
    assert c == pytest.approx([4.0, 4.0])


def test_carrot_projects_when_far_from_path() -> None:
    c, _ = carrot(PATH, np.array([2.0, -3.0]), 2.0)
    assert c == pytest.approx([2.0, 0.0])


def test_progress_never_goes_back() -> None:
    # a path that doubles back: from segment 2 on, the robot is nearest segment 2 even though
    # segment 0 passes closer
    path = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 0.5], [0.0, 0.5]])
    seg, _, _ = closest_segment(path, np.array([1.0, 0.1]), from_segment=2)
    assert seg == 2


def _near(points: np.ndarray):
    def near(centre: np.ndarray, radius: float) -> np.ndarray:
        return points[np.hypot(*(points - centre).T) <= radius] if len(points) else points

    return near


NO_WALLS = _near(np.zeros((0, 2)))


def test_shortcut_start_drops_a_leg_back_to_the_graph() -> None:
    # the plan runs back to a node beside the robot before going on (the hallway's room nodes)
    path = np.array([[0.0, 0.0], [-0.5, 0.0], [-0.5, 0.8], [6.0, 0.8], [9.0, 3.0]])
    out = shortcut_start(path, NO_WALLS, 0.35)
    # the vertices skipped lie within 3 m of the start (along the path); the one joined may be far
    assert out.tolist() == [[0.0, 0.0], [6.0, 0.8], [9.0, 3.0]]


def test_shortcut_start_keeps_vertices_a_wall_stands_between() -> None:
    path = np.array([[0.0, 0.0], [-0.5, 0.0], [-0.5, 0.8], [6.0, 0.8]])
    wall = np.array([[x, 0.4] for x in np.linspace(-0.2, 6.5, 120)])  # between the start and the leg on
    out = shortcut_start(path, _near(wall), 0.35)
    assert out.tolist() == path.tolist()
    # a wall far along the shortcut (beyond max_len of the start) is seen too
    far_wall = np.array([[5.0, y] for y in np.linspace(0.0, 1.0, 30)])
    assert shortcut_start(path, _near(far_wall), 0.35).tolist() == [[0.0, 0.0], [-0.5, 0.8], [6.0, 0.8]]
    assert shortcut_start(path[:2], _near(wall), 0.35).tolist() == path[:2].tolist()


def test_shortcut_start_never_skips_vertices_beyond_max_len() -> None:
    path = np.array([[0.0, 0.0], [-2.0, 0.0], [-2.0, 2.0], [5.0, 2.0]])  # 4 m back before going on
    assert shortcut_start(path, NO_WALLS, 0.35, max_len=3.0).tolist() == [[0.0, 0.0], [-2.0, 2.0], [5.0, 2.0]]


def test_real_plans_that_double_back_are_shortened() -> None:
    from agentd.sim.runner import _world

    def length(p: np.ndarray) -> float:
        return float(np.hypot(*np.diff(p, axis=0).T).sum())

    cases = [
        ("hallway", (-7.05, -0.8), (6.7, 0.3)),  # beside its room node: the plan first goes back
        ("doorway-swap", (2.14, 1.05), (7.15, 4.2)),  # past the door, replanning: back to the door node
    ]
    for name, start, goal in cases:
        w = _world(name)
        plan = w.graph.plan(np.array(start), np.array(goal))
        out = shortcut_start(plan, lambda c, r, w=w: w.cloud.near(float(c[0]), float(c[1]), r), 0.35)
        assert length(out) < length(plan) - 0.5, name
        assert np.allclose(out[0], plan[0])
        assert np.allclose(out[-1], plan[-1])


def test_shortcut_start_joins_a_goal_close_by_however_long_the_plan_to_it() -> None:
    # just past its goal, a robot's new plan runs back 4 m to the door node and out again
    path = np.array([[3.3, 4.4], [2.0, 0.0], [1.2, 4.7], [2.55, 4.95]])
    assert shortcut_start(path, NO_WALLS, 0.35, max_len=3.0).tolist() == [[3.3, 4.4], [2.55, 4.95]]
    # not through a wall
    wall = np.array([[x, 4.7] for x in np.linspace(2.0, 3.8, 40)])
    assert shortcut_start(path, _near(wall), 0.35, max_len=3.0).tolist() == path.tolist()


def test_a_robot_replanning_just_past_its_goal_is_not_sent_back_to_the_door() -> None:
    """doorway 10, trial 13: r8 overshot its goal (2.55, 4.95) and replanned from (3.5, 4.4); the
    plan went back to the door's node (2, 0), so r8 joined the door's conflict heading in, stood
    aside there for the robots still coming out and blocked them: a deadlock ending."""
    from agentd.sim.runner import _world

    w = _world("doorway")
    plan = w.graph.plan(np.array([3.47, 4.4]), np.array([2.55, 4.95]))
    assert np.hypot(*(plan - [2.0, 0.0]).T).min() < 0.5  # the graph's plan does go by the door
    out = shortcut_start(plan, lambda c, r: w.cloud.near(float(c[0]), float(c[1]), r), 0.35)
    assert out.tolist() == [[3.47, 4.4], [2.55, 4.95]]


# a thin wall at x = 0 with a 0.5 m gap at |y| < 0.25 (doorway-lab), sampled every 2 cm
GAP_WALL = np.array([[0.0, y] for y in np.arange(-1.5, 1.51, 0.02) if abs(y) >= 0.25])
GAP_PLAN = np.array([[-1.45, 1.07], [-0.5, 0.0], [0.35, 0.0], [1.2, -0.85]])


def test_point_along_walks_the_path() -> None:
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    assert point_along(path, 0.5).tolist() == [0.5, 0.0]
    assert point_along(path, 2.0).tolist() == [1.0, 1.0]
    assert point_along(path, 9.0).tolist() == [1.0, 2.0]


def test_lineup_carrot_lies_on_the_axis_of_the_tight_segment() -> None:
    near = _near(GAP_WALL)
    # off the axis, before the gap: the carrot is on the line y = 0, 1 m beyond the projection
    p = np.array([-1.2, 0.6])
    got = lineup_carrot(GAP_PLAN, p, 0, near, 0.35, 1.0, 2.5)
    assert got is not None
    assert got.tolist() == pytest.approx([-0.2, 0.0])
    # the plain carrot there would cut the corner toward the gap at an angle
    plain, _ = carrot(GAP_PLAN, p, 1.5)
    assert abs(plain[1]) < 1e-9 and plain[0] > 0.0
    # near the segment's end, the look-ahead goes on along the path beyond it
    q = lineup_carrot(GAP_PLAN, np.array([0.0, 0.05]), 1, near, 0.35, 1.0, 2.5)
    assert q is not None
    beyond = np.array([0.35, 0.0]) + 0.65 * np.array([0.85, -0.85]) / np.hypot(0.85, 0.85)
    assert q.tolist() == pytest.approx(beyond.tolist())
    # past the segment, or with no wall near it, or too far ahead: none (the plain carrot applies)
    assert lineup_carrot(GAP_PLAN, np.array([0.6, -0.2]), 2, near, 0.35, 1.0, 2.5) is None
    assert lineup_carrot(GAP_PLAN, p, 0, NO_WALLS, 0.35, 1.0, 2.5) is None
    assert lineup_carrot(GAP_PLAN, p, 0, near, 0.35, 1.0, 0.5) is None
    # a gap with room to spare is not tight
    assert lineup_carrot(GAP_PLAN, p, 0, near, 0.2, 1.0, 2.5) is None


def test_a_car_keeps_the_vertex_that_lines_it_up_with_the_lab_gap() -> None:
    """doorway-lab: a start 1.2 m off the gap's axis. With the car's slack (0.15 m beyond its
    0.20 m half width and margin) the plan is not shortcut straight through the 0.5 m gap at 40°."""
    from agentd.sim.runner import _world

    w = _world("doorway-lab")
    near = lambda c, r: w.cloud.near(float(c[0]), float(c[1]), r)  # noqa: E731
    plan = w.graph.plan(np.array([-1.79, -0.22]), np.array([1.2, -0.85]))
    car = shortcut_start(plan, near, 0.35)
    assert np.hypot(*(car - [-0.5, 0.0]).T).min() < 0.05
    target = lineup_carrot(car, np.array([-1.79, -0.22]), 0, near, 0.35, 1.0, 2.5)
    assert target is not None and abs(target[1]) < 1e-9
    # without the slack (the car's 0.20 m alone) the shortcut cuts straight through the gap
    assert np.hypot(*(shortcut_start(plan, near, 0.2) - [-0.5, 0.0]).T).min() > 0.5
    # decide() plans with the slack for a car
    from agentd.agent import Memory, Observation, RobotSpec, decide
    from agentd.core.config import load_robot_config
    from agentd.core.types import Pose, RobotState, Twist

    spec = RobotSpec("r0", load_robot_config("f110"), planner="only-local")
    own = RobotState("r0", Pose(-1.79, -0.22, 0.1), Twist(), spec.footprint, spec.limits.max_speed)
    _, mem = decide(Observation(0.0, own, (), (1.2, -0.85), spec, w, 0.025), Memory())
    assert mem.plan is not None
    assert np.hypot(*(mem.plan - [-0.5, 0.0]).T).min() < 0.05
