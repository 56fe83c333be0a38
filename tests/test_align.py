"""The common stamp (agentd.priority.align): observers with different-age copies judge alike."""

from __future__ import annotations

import math

import pytest

from agentd.core.types import Footprint, Pose, RobotState, Twist
from agentd.priority.align import (
    DELAY_MAX_S,
    DELAY_WINDOW_S,
    KEEP_S,
    arrival_ages,
    common_stamp,
    interpolate,
    reference_delay,
    remember,
    state_at,
)

FP = Footprint(0.5, 0.4)
DT = 0.025


def turning(k: int, rid: str = "b", stale: bool = False) -> RobotState:
    """Robot ``rid`` on a circle of radius 0.5 m at 1 m/s (2 rad/s), at step ``k``: exact states."""
    t = k * DT
    th = 2.0 * t
    pose = Pose(0.5 * math.sin(th), 0.5 - 0.5 * math.cos(th), th)
    return RobotState(rid, pose, Twist(1.0, 0.0, 2.0), FP, 2.0, stamp=t, stale=stale)


def test_reference_delay_is_the_largest_recent_arrival_delay_within_bounds() -> None:
    hist: tuple[tuple[float, float], ...] = ()
    d, hist = reference_delay(hist, 0.0, [], DT)
    assert d is None  # nothing arrived yet
    d, hist = reference_delay(hist, 1.0, [0.1, 0.15, 0.125], DT)
    assert d == pytest.approx(0.15)  # the oldest
    d, hist = reference_delay(hist, 1.5, [0.1], DT)
    assert d == pytest.approx(0.15)  # remembered over the window
    d, hist = reference_delay(hist, 1.0 + DELAY_WINDOW_S + 0.01, [0.1], DT)
    assert d == pytest.approx(0.1)  # forgotten after it
    d, _ = reference_delay(hist, 2.2, [0.101], DT)
    assert d == pytest.approx(0.125)  # rounded up to whole periods
    d, _ = reference_delay((), 2.2, [0.101])
    assert d == pytest.approx(0.101)  # not rounded without a period
    d, _ = reference_delay((), 3.0, [5.0], DT)
    assert d == pytest.approx(DELAY_MAX_S)  # a very late robot does not hold everyone back


def test_arrival_ages_count_what_came_this_cycle_not_what_is_held() -> None:
    """A robot whose messages were lost holds an old state: that age is not a delay of the network
    (each observer loses different messages, and would set a different common stamp)."""
    t = 1.0
    held = {"b": (turning(30),), "c": (turning(36),)}  # c's state of 0.9 s: 4 cycles old
    others = (turning(30), turning(36, "c"))  # b: nothing new (lost), c: nothing new either
    assert arrival_ages(t, others, (), held) == []
    others = (turning(30), turning(37, "c"))  # c: a new one, 3 cycles old
    assert arrival_ages(t, others, (), held) == [pytest.approx(3 * DT)]
    # with the arrivals listed, a late one (older than the latest) counts with its own delay
    arrived = (turning(37, "c"), turning(35, "b"))
    assert sorted(arrival_ages(t, others, arrived, held)) == pytest.approx([3 * DT, 3 * DT, 5 * DT])


def test_common_stamp_never_goes_back() -> None:
    assert common_stamp(1.0, None, None) is None
    assert common_stamp(1.0, 0.1, None) == pytest.approx(0.9)
    assert common_stamp(1.025, 0.15, 0.9) == pytest.approx(0.9)  # the delay grew: it waits
    assert common_stamp(1.05, 0.15, 0.9) == pytest.approx(0.9)
    assert common_stamp(1.075, 0.15, 0.9) == pytest.approx(0.925)
    assert common_stamp(1.1, None, 0.925) == pytest.approx(0.925)  # nothing fresh: as it was


def test_interpolation_between_two_cycles_is_close_to_exact() -> None:
    """Two cycles apart on a 0.5 m circle at 2 rad/s (a robot turning hard): the state between
    is within a millimetre and 0.01° of the true one; extrapolating one cycle further with a
    yaw rate 0.5 rad/s off, as a copy received a cycle earlier can be, is 0.7° off."""
    a, b, truth = turning(0), turning(2), turning(1)
    mid = interpolate(a, b, truth.stamp)
    assert mid.stamp == truth.stamp and mid.robot_id == "b"
    assert math.hypot(mid.pose.x - truth.pose.x, mid.pose.y - truth.pose.y) < 1e-3
    assert abs(mid.pose.theta - truth.pose.theta) < math.radians(0.01)
    wrong = abs((2.0 - 0.5) * DT - 2.0 * DT)
    assert math.degrees(wrong) > 0.7
    # the heading goes the short way round across ±π
    p = RobotState("c", Pose(0, 0, math.pi - 0.1), Twist(), FP, 2.0, stamp=0.0)
    q = RobotState("c", Pose(0, 0, -math.pi + 0.1), Twist(), FP, 2.0, stamp=1.0)
    assert abs(abs(interpolate(p, q, 0.5).pose.theta) - math.pi) < 1e-9


def test_state_at_takes_the_exact_stamp_else_interpolates_else_the_latest() -> None:
    got = (turning(0), turning(2), turning(3))
    assert state_at(got, 2 * DT) is got[1]  # that stamp: the state itself
    mid = state_at(got, DT)
    assert mid.stamp == pytest.approx(DT) and mid.pose != got[0].pose and mid.pose != got[1].pose
    assert state_at(got, 5 * DT) is got[2]  # nothing newer: the latest, as received
    assert state_at(got, -DT) is got[2]  # nothing before the stamp: the latest
    stale = (turning(0), turning(3, stale=True))
    assert state_at(stale, DT) is stale[1]  # stale: as it is


def test_remember_orders_late_arrivals_and_trims() -> None:
    kept = remember({}, (turning(3),), (turning(1), turning(3)), 2 * DT)
    assert [round(s.stamp / DT) for s in kept["b"]] == [1, 3]
    # a late message (stamp 2) arrives after the newer one, and one again (stamp 3)
    kept = remember(kept, (turning(4),), (turning(4), turning(2), turning(3)), 2 * DT)
    assert [round(s.stamp / DT) for s in kept["b"]] == [1, 2, 3, 4]
    # far later: only what is needed around the common stamp is kept
    far = 200
    kept = remember(kept, (turning(far),), (turning(far),), far * DT - 0.1)
    assert [round(s.stamp / DT) for s in kept["b"]] == [4, far]  # the last before it, the latest
    steps = list(range(far, far + 40))
    for k in steps:
        kept = remember(kept, (turning(k),), (turning(k),), k * DT - 0.1)
    stamps = [s.stamp for s in kept["b"]]
    assert min(stamps) >= steps[-1] * DT - 0.1 - KEEP_S - 1e-9 and max(stamps) == steps[-1] * DT
    # a stale latest replaces the history; a robot no longer observed is forgotten
    kept = remember(kept, (turning(far + 41, stale=True), turning(3, "c")), (), far * DT)
    assert len(kept["b"]) == 1 and kept["b"][0].stale and set(kept) == {"b", "c"}
    assert set(remember(kept, (turning(3, "c"),), (), 0.0)) == {"c"}


def test_two_observers_with_different_age_copies_judge_alike() -> None:
    """Observer A got every state of robot b; observer B only every other one, the last a cycle
    later than A's. At the common stamp both hold the same state of b, to a millimetre."""
    a_hist: dict[str, tuple[RobotState, ...]] = {}
    b_hist: dict[str, tuple[RobotState, ...]] = {}
    for k in range(10):
        a_hist = remember(a_hist, (turning(k),), (turning(k),), k * DT)
        if k % 2 == 0:
            b_hist = remember(b_hist, (turning(k),), (turning(k),), k * DT)
    stamp = 7 * DT
    sa, sb = state_at(a_hist["b"], stamp), state_at(b_hist["b"], stamp)
    assert sa.stamp == sb.stamp == pytest.approx(stamp)
    assert math.hypot(sa.pose.x - sb.pose.x, sa.pose.y - sb.pose.y) < 1e-3
    assert abs(sa.pose.theta - sb.pose.theta) < math.radians(0.05)


def test_jitter_no_longer_splits_the_conflict_set() -> None:
    """Doorway, 5 robots, trial 2, a 2 cm localization error, 100 ms latency and 0-50 ms jitter
    per message: without the common stamp (each observer extrapolating its own latest copy) σ
    agreement was 0.916; with it, 1.000."""
    from agentd.sim.runner import RunSpec, run_trial

    m, _ = run_trial(RunSpec("doorway", 5, 1, 1, sensing="jitter"), 2)
    assert m["success"] == 1.0 and m["collisions"] == 0.0
    assert m["sigma_agreement"] is not None and m["sigma_agreement"] >= 0.99
