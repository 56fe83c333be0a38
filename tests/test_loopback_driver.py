"""The loopback driver: the simulator's kinematic model, run in (injected) real time behind the driver API."""

from __future__ import annotations

import math
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agentd.core.config import ConfigError, load_robot_config
from agentd.core.types import STOP, Command, KinematicModel, Pose, Twist
from agentd.drivers import DriverError
from agentd.drivers.loopback import MAX_DT, LoopbackDriver
from agentd.sim.kinematics import KinematicState, step

KINDS = ("f110", "jackal", "spot")
CMDS = {"f110": Command(1.2, 0.0, 0.9), "jackal": Command(1.5, 0.0, -1.0), "spot": Command(0.6, 0.3, 0.5)}


class FakeClock:
    def __init__(self, t: float = 50.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def _reference(kind: str, start: Pose, plan: list[tuple[Command, int]]) -> KinematicState:
    cfg = load_robot_config(kind)
    s = KinematicState(start, Twist())
    for cmd, n in plan:
        for _ in range(n):
            s = step(s, cmd, cfg.limits_obj(), cfg.kinematics.model, MAX_DT)
    return s


def _close(a: Pose, b: Pose, tol: float = 1e-9) -> bool:
    dth = math.atan2(math.sin(a.theta - b.theta), math.cos(a.theta - b.theta))
    return abs(a.x - b.x) <= tol and abs(a.y - b.y) <= tol and abs(dth) <= tol


@pytest.mark.parametrize("kind", KINDS)
def test_constant_command_for_1s_matches_40_simulator_steps(kind: str) -> None:
    clock = FakeClock()
    start = Pose(1.0, -2.0, 0.3)
    drv = LoopbackDriver(load_robot_config(kind), clock)
    drv.set_pose(start)
    t0 = clock.t
    with drv:
        for k in range(40):  # the daemon: one send per 25 ms cycle
            clock.t = t0 + k * 0.025
            drv.send(CMDS[kind])
        clock.t = t0 + 1.0
        odom = drv.read()
    ref = _reference(kind, start, [(CMDS[kind], 40)])
    assert _close(odom.pose, ref.pose), (odom.pose, ref.pose)
    assert odom.twist == pytest.approx(ref.twist, abs=1e-9)
    assert odom.stamp == t0 + 1.0
    assert math.hypot(odom.pose.x - start.x, odom.pose.y - start.y) > 0.3  # it really moved


@pytest.mark.parametrize("kind", KINDS)
def test_a_long_gap_is_sub_stepped(kind: str) -> None:
    clock = FakeClock()
    drv = LoopbackDriver(load_robot_config(kind, ["driver.start=[0.5, 0.5, 1.0]"]), clock)
    with drv:
        drv.send(CMDS[kind])
        clock.t += 0.4  # one read 0.4 s later (under the deadman): 16 sub-steps of 25 ms
        odom = drv.read()
    assert _close(odom.pose, _reference(kind, Pose(0.5, 0.5, 1.0), [(CMDS[kind], 16)]).pose)


def test_deadman_brakes_from_the_exact_deadline() -> None:
    clock = FakeClock()
    drv = LoopbackDriver(load_robot_config("jackal"), clock)
    t0 = clock.t
    with drv:
        drv.send(Command(1.5, 0.0, 0.5))
        clock.t = t0 + 2.0  # the planner went quiet for 2 s
        odom = drv.read()
        assert drv.stats.deadman_stops == 1
        assert drv.applied[-1].command == STOP
        assert drv.applied[-1].stamp == pytest.approx(t0 + 0.5)
        assert odom.twist.speed == 0.0 and odom.twist.omega == 0.0
        ref = _reference("jackal", Pose(0, 0, 0), [(Command(1.5, 0.0, 0.5), 20), (STOP, 60)])
        assert _close(odom.pose, ref.pose)
        clock.t += 1.0
        assert not drv.tick()  # already stopped: once
        drv.send(Command(1.0))  # resumes normally
        clock.t += 0.1
        assert drv.read().twist.vx > 0
    assert drv.stats.deadman_stops == 1


def test_close_leaves_the_robot_commanded_to_zero_even_after_an_exception() -> None:
    clock = FakeClock()
    drv = LoopbackDriver(load_robot_config("spot"), clock)
    with pytest.raises(ZeroDivisionError), drv:
        drv.send(Command(0.8, 0.2, 0.3))
        clock.t += 0.1
        _ = 1 / 0
    assert drv.applied[-1].command.is_zero()
    assert drv.applied[-1].stamp == clock.t
    assert drv.last_command == STOP
    with pytest.raises(DriverError):
        drv.read()


def test_nan_command_stops_the_loopback_robot() -> None:
    clock = FakeClock()
    with LoopbackDriver(load_robot_config("f110"), clock) as drv:
        drv.send(Command(1.0, 0.0, 0.2))
        clock.t += 0.2
        drv.send(Command(math.nan, 0.0, 0.0))
        assert drv.applied[-1].command == STOP and drv.stats.nonfinite == 1
        clock.t += 1.0
        assert drv.read().twist.vx == 0.0


def test_start_pose_and_history_from_config() -> None:
    clock = FakeClock()
    cfg = load_robot_config("jackal", ["driver.start=2.0,3.0,1.5", "driver.history=3"])
    with LoopbackDriver(cfg, clock) as drv:
        assert drv.read().pose == Pose(2.0, 3.0, 1.5)
        assert drv.localization == "exact"
        for k in range(10):
            clock.t += 0.01
            drv.send(Command(0.1 * k))
        assert len(drv.applied) == 3
        assert [a.command.vx for a in drv.applied] == pytest.approx([0.7, 0.8, 0.9])
    for bad in ("[1, 2, 3, 4]", "abc", "[1, .nan, 0]", "{x: 1}", "[true, 1]"):
        with pytest.raises(ConfigError, match=r"driver\.start"):
            LoopbackDriver(load_robot_config("jackal", [f"driver.start={bad}"]))
    with pytest.raises(ConfigError, match=r"driver\.history"):
        LoopbackDriver(load_robot_config("jackal", ["driver.history=0"]))


_cmd = st.tuples(
    st.floats(min_value=-5, max_value=5),
    st.floats(min_value=-5, max_value=5),
    st.floats(min_value=-8, max_value=8),
)


@pytest.mark.parametrize("kind", KINDS)
@settings(max_examples=40, deadline=None)
@given(seq=st.lists(st.tuples(st.floats(min_value=0.0, max_value=0.3), _cmd), min_size=1, max_size=30))
def test_loopback_never_exceeds_speed_or_acceleration_limits(
    kind: str, seq: list[tuple[float, tuple[float, float, float]]]
) -> None:
    cfg = load_robot_config(kind)
    lim, model = cfg.limits_obj(), cfg.kinematics.model
    a_max = max(lim.max_accel, lim.max_decel)
    clock = FakeClock()
    eps = 1e-9
    with LoopbackDriver(cfg, clock) as drv:
        prev = drv.read()
        for gap, (vx, vy, w) in seq:
            clock.t += gap
            drv.send(Command(vx, vy, w))
            cur = drv.read()
            dt = cur.stamp - prev.stamp
            tw, pt = cur.twist, prev.twist
            assert tw.speed <= lim.max_speed + eps
            assert abs(tw.omega) <= lim.max_omega + eps
            if model is KinematicModel.HOLONOMIC:
                # each component ramps at most a_max·dt, then the combined speed is projected onto
                # the max_speed disc (which never lengthens a change): |Δv| ≤ √2·a_max·dt
                assert abs(tw.vy) <= lim.max_lateral_speed + eps
                assert math.hypot(tw.vx - pt.vx, tw.vy - pt.vy) <= math.sqrt(2) * a_max * dt + eps
            else:
                assert abs(tw.vx - pt.vx) <= a_max * dt + eps
                assert tw.vy == 0.0
            if model is KinematicModel.ACKERMANN:
                assert abs(drv.state.curvature) <= lim.max_curvature + eps
            else:
                assert abs(tw.omega - pt.omega) <= lim.max_alpha * dt + eps
            prev = cur


def test_real_clock_smoke() -> None:
    with LoopbackDriver(load_robot_config("jackal")) as drv:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.15:
            drv.send(Command(1.0))
            time.sleep(0.02)
        odom = drv.read()
    assert odom.pose.x > 0.0 and abs(odom.pose.y) < 1e-9
    assert drv.applied[-1].command == STOP
