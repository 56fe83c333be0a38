"""One robot of each kind drives a 137 m route across the real AHG2 floor (UT AMRL) without contact,
and one robot of each kind reaches its goal in every bundled scenario it fits."""

from __future__ import annotations

from pathlib import Path

import pytest

from agentd.core.config import load_robot_config
from agentd.sim.runner import RunSpec, run_trial
from agentd.sim.scenario import ScenarioError, check_fit, list_bundled_scenarios, load_scenario
from tests.shared_data import SHARED_MAPS

KINDS = ("jackal", "f110", "spot")


def _ahg2_scenario(tmp_path: Path) -> Path:
    path = tmp_path / "ahg2-route.scenario.yaml"
    path.write_text(
        f"""
description: across AHG2, graph node 21 to node 26 (137 m along the navigation graph)
map: {SHARED_MAPS / "amrl" / "AHG2"}
defaults: {{robots: 1, time_limit: 240.0}}
robots:
  - {{start: [77.16, 37.01, 3.14], goal: [9.63, 41.17]}}
"""
    )
    return path


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_route_across_ahg2(tmp_path: Path, kind: str) -> None:
    scenario = _ahg2_scenario(tmp_path)
    m, rec = run_trial(RunSpec(str(scenario), 1, 1, 0, "snupi", kinds=(kind,)), 0, keep_record=True)
    assert rec is not None
    assert m["collisions"] == 0
    assert m["success"] == 1.0, rec.ended_by
    # it really crossed the floor: more than 60 m from the start in x
    assert rec.poses[0, 0, 0] - rec.poses[-1, 0, 0] > 60.0


@pytest.mark.parametrize("scenario", list_bundled_scenarios())
@pytest.mark.parametrize("kind", KINDS)
def test_one_robot_of_each_kind_in_every_scenario_it_fits(scenario: str, kind: str) -> None:
    sc = load_scenario(scenario)
    try:
        check_fit(sc, load_robot_config(kind))
    except ScenarioError as exc:
        assert kind in str(exc)  # refused with a message that names the kind
        return
    m, _ = run_trial(RunSpec(scenario, 1, 1, 3, "snupi", kinds=(kind,)), 0)
    assert m["success"] == 1.0
    assert m["collisions"] == 0
