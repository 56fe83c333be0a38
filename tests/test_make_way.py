"""Make way (agentd.agent): a robot held for its turn backs off out of the way of a robot whose turn
comes first and that comes toward it — the oncoming batch leaving a head-on zone.

Judged from observed poses and velocities only, like σ itself.
"""

from __future__ import annotations

import math

import pytest

from agentd.agent import Memory, Observation, RobotSpec
from agentd.core.config import load_robot_config
from agentd.core.types import Pose, RobotState, Twist
from agentd.priority.policy import PriorityMemory
from agentd.recovery import in_the_way
from agentd.sim.runner import RunSpec, _world, run_trial

SPEC = RobotSpec("r1", load_robot_config("jackal"))
WORLD = _world("hallway")


def _obs(other_pose: Pose, other_twist: Twist) -> Observation:
    own = RobotState("r1", Pose(0.0, 0.0, math.pi), Twist(), SPEC.footprint, 2.0)
    other = RobotState("r0", other_pose, other_twist, SPEC.footprint, 2.0)
    return Observation(0.0, own, (other,), (-5.0, 0.0), SPEC, WORLD)


def _mem(turn: int) -> Memory:
    order = ("r0", "r1") if turn == 2 else ("r1", "r0")
    return Memory(priority=PriorityMemory(sigma_views={"corridor": order}, sigma={"corridor": turn}))


@pytest.mark.parametrize(
    ("pose", "twist", "turn", "expected"),
    [
        (Pose(-1.5, 0.0, 0.0), Twist(1.0, 0.0, 0.0), 2, True),  # it comes straight at us
        (Pose(-1.5, 0.3, 0.0), Twist(1.0, 0.0, 0.0), 2, True),  # a little off our line: still its lane
        (Pose(-1.5, 1.2, 0.0), Twist(1.0, 0.0, 0.0), 2, False),  # passes well beside us
        (Pose(-1.5, 0.0, math.pi), Twist(1.0, 0.0, 0.0), 2, False),  # drives away from us
        (Pose(-3.0, 0.0, 0.0), Twist(1.0, 0.0, 0.0), 2, False),  # still far off
        (Pose(-1.0, 0.0, 0.0), Twist(), 2, True),  # stands facing us, near (stuck in front of us)
        (Pose(-2.0, 0.0, 0.0), Twist(), 2, False),  # stands facing us, farther
        (Pose(-1.5, 0.0, 0.0), Twist(1.0, 0.0, 0.0), 1, False),  # our turn comes first
        (Pose(math.nan, 0.0, 0.0), Twist(1.0, 0.0, 0.0), 2, False),  # a broken observation is ignored
    ],
)
def testin_the_way(pose: Pose, twist: Twist, turn: int, expected: bool) -> None:
    assert in_the_way(_obs(pose, twist), _mem(turn)) is expected


def test_a_robot_outside_any_conflict_never_makes_way() -> None:
    obs = _obs(Pose(-1.5, 0.0, 0.0), Twist(1.0, 0.0, 0.0))
    assert in_the_way(obs, Memory()) is False
    assert in_the_way(obs, Memory(priority=PriorityMemory())) is False


@pytest.mark.parametrize(("scenario", "n", "trial"), [("hallway", 3, 13)])
def test_head_on_trials_where_a_waiting_robot_blocked_the_way_out(scenario: str, n: int, trial: int) -> None:
    # hallway 3, trial 13: r1 waited at the corridor mouth, r0 could not turn out toward its goal and
    # stuck in the mouth, r2 behind it: a 75 s time-out. (doorway-swap 7, trial 0, the other trial
    # make way fixed, no longer replays that situation since a0bfbc1 changed the first cycles of σ:
    # it now ends by SocialGym's deadlock rule while its last robot, alone, turns in place toward
    # the door after waiting 1.8 s for its turn; see the README's known gaps)
    m, _ = run_trial(RunSpec(scenario, n, trials=25, seed=1), trial)
    assert m["success"] == 1.0
    assert m["collisions"] == 0
