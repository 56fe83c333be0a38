from __future__ import annotations

import math

import numpy as np
import pytest

from agentd.planner.carrot import carrot, closest_segment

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
