from __future__ import annotations

import math

import numpy as np
import pytest

from agentd.planner.carrot import carrot, closest_segment, shortcut_start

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


def test_shortcut_start_drops_a_leg_back_to_the_graph() -> None:
    # the plan runs back to a node beside the robot before going on (the hallway's room nodes)
    path = np.array([[0.0, 0.0], [-0.5, 0.0], [-0.5, 0.8], [1.2, 0.8], [6.0, 0.8]])
    out = shortcut_start(path, np.zeros((0, 2)), 0.35)
    assert out.tolist() == [[0.0, 0.0], [1.2, 0.8], [6.0, 0.8]]  # 6.0 is beyond 3 m of path


def test_shortcut_start_keeps_vertices_a_wall_stands_between() -> None:
    path = np.array([[0.0, 0.0], [-0.5, 0.0], [-0.5, 0.8], [1.2, 0.8]])
    wall = np.array([[x, 0.4] for x in np.linspace(-0.2, 1.5, 30)])  # between the start and the leg on
    out = shortcut_start(path, wall, 0.35)
    assert out.tolist() == path.tolist()
    # a two-point plan and a plan that runs straight on are left alone
    assert shortcut_start(path[:2], wall, 0.35).tolist() == path[:2].tolist()


def test_hallway_start_beside_its_room_node_heads_for_the_corridor() -> None:
    from agentd.sim.runner import _world

    w = _world("hallway")
    start = np.array([-7.05, -0.8])
    plan = w.graph.plan(start, np.array([6.7, 0.3]))
    assert plan[1][0] < start[0]  # the raw plan first goes back, away from the corridor
    out = shortcut_start(plan, w.cloud.near(*start, 3.5), 0.35)
    assert out[1][0] > start[0]  # the shortcut goes on toward it
    assert np.allclose(out[-1], plan[-1])
