"""The driver protocol (drivers/base.py) and the registry: safety every driver gets from the base class.

A recording fake driver stands in for a robot; time is an injected clock, so the deadman is tested
without sleeping (one short test runs the real watchdog thread).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agentd.core.config import ConfigError, RobotConfig, load_robot_config
from agentd.core.types import STOP, Command, KinematicModel, Pose, Twist
from agentd.drivers import (
    Driver,
    DriverError,
    DriverFault,
    DriverTimeout,
    DriverUnavailable,
    Odometry,
    UnknownDriverError,
    available_drivers,
    create_driver,
    describe_drivers,
    load_driver,
)
from agentd.drivers.loopback import LoopbackDriver

KINDS = ("f110", "jackal", "spot")
CONFIGS = {k: load_robot_config(k) for k in KINDS}


class FakeClock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


class FakeDriver(Driver):
    """Records what reaches the robot."""

    def __init__(self, config: RobotConfig, clock=time.monotonic) -> None:
        super().__init__(config, clock)
        self.sent: list[Command] = []
        self.calls: list[str] = []
        self.fail_stop: Exception | None = None

    def _open(self) -> None:
        self.calls.append("open")

    def _read(self) -> Odometry:
        return Odometry(Pose(0.0, 0.0, 0.0), Twist(), self.clock())

    def _send(self, cmd: Command) -> None:
        self.sent.append(cmd)

    def _stop(self) -> None:
        self.calls.append("stop")
        if self.fail_stop is not None:
            raise self.fail_stop
        super()._stop()

    def _close(self) -> None:
        self.calls.append("close")


def _within_limits(cmd: Command, cfg: RobotConfig) -> None:
    lim, model = cfg.limits_obj(), cfg.kinematics.model
    assert all(math.isfinite(v) for v in (cmd.vx, cmd.vy, cmd.omega))
    assert abs(cmd.vx) <= lim.max_speed
    assert abs(cmd.omega) <= lim.max_omega
    assert math.hypot(cmd.vx, cmd.vy) <= lim.max_speed
    if model is KinematicModel.HOLONOMIC:
        assert abs(cmd.vy) <= lim.max_lateral_speed
    else:
        assert cmd.vy == 0.0
    if model is KinematicModel.ACKERMANN:
        assert abs(cmd.omega) <= lim.max_curvature * abs(cmd.vx)


# ================================================================================================ clamp
_any = st.floats(allow_nan=True, allow_infinity=True)
_big = st.floats(min_value=-50, max_value=50)


@pytest.mark.parametrize("kind", KINDS)
@settings(max_examples=300, deadline=None)
@given(vx=st.one_of(_big, _any), vy=st.one_of(_big, _any), w=st.one_of(_big, _any))
def test_clamp_never_exceeds_limits(kind: str, vx: float, vy: float, w: float) -> None:
    cfg = CONFIGS[kind]
    drv = FakeDriver(cfg, FakeClock())
    out = drv.clamp(Command(vx, vy, w))
    _within_limits(out, cfg)
    assert drv.clamp(out) == out  # idempotent
    with drv:
        drv.send(Command(vx, vy, w))
        assert drv.sent, "send must reach the robot (or stop it)"
        for c in drv.sent:
            _within_limits(c, cfg)


@pytest.mark.parametrize("kind", KINDS)
def test_clamp_keeps_commands_within_limits_unchanged(kind: str) -> None:
    cfg = CONFIGS[kind]
    lim = cfg.limits_obj()
    drv = FakeDriver(cfg, FakeClock())
    v = 0.5 * lim.max_speed
    w = 0.5 * min(lim.max_omega, lim.max_curvature * v)
    vy = 0.2 * lim.max_lateral_speed
    cmd = Command(v, vy, w)
    assert drv.clamp(cmd) == cmd
    assert drv.stats.clamped == 0


def test_ackermann_cannot_turn_in_place() -> None:
    drv = FakeDriver(CONFIGS["f110"], FakeClock())
    assert drv.clamp(Command(0.0, 0.0, 1.0)) == Command(0.0, 0.0, 0.0)
    k = CONFIGS["f110"].limits_obj().max_curvature
    assert drv.clamp(Command(-1.0, 0.0, 3.0)).omega == pytest.approx(k * 1.0)


# ============================================================================================== deadman
def _opened(kind: str = "jackal", *overrides: str) -> tuple[FakeDriver, FakeClock]:
    clock = FakeClock()
    drv = FakeDriver(load_robot_config(kind, list(overrides)), clock)
    drv.open()
    return drv, clock


def test_deadman_stops_exactly_once_then_commands_resume() -> None:
    drv, clock = _opened()
    assert drv.deadman_s == 0.5
    t0 = clock.t
    drv.send(Command(1.0, 0.0, 0.0))
    fired = []
    for k in range(1, 81):  # 2 s of silence, ticked every 25 ms
        clock.t = t0 + k * 0.025
        if drv.tick():
            fired.append(clock.t - t0)
    assert len(fired) == 1 and 0.5 < fired[0] <= 0.5 + 0.025 + 1e-9
    assert drv.sent == [Command(1.0, 0.0, 0.0), STOP]
    assert drv.stats.deadman_stops == 1 and drv.last_command == STOP

    # a new send resumes normally, and the deadman re-arms
    t1 = clock.t
    drv.send(Command(0.5, 0.0, 0.1))
    assert drv.sent[-1] == Command(0.5, 0.0, 0.1)
    clock.t = t1 + 0.5  # exactly the deadman time: not yet
    assert not drv.tick()
    clock.t = t1 + 0.51
    assert drv.tick()
    assert not drv.tick(t1 + 5.0)
    assert drv.sent[-1] == STOP and drv.stats.deadman_stops == 2


def test_deadman_is_not_armed_before_the_first_send_nor_after_a_stop() -> None:
    drv, clock = _opened()
    assert not drv.tick(clock.t + 10)
    drv.send(Command(1.0))
    drv.stop()
    assert not drv.tick(clock.t + 10)
    assert drv.stats.deadman_stops == 0 and drv.stats.stops == 1


def test_deadman_config() -> None:
    drv, _ = _opened("spot", "driver.deadman_s=0.2")
    assert drv.deadman_s == 0.2
    for bad in ("1.5", "0", "-0.1", "abc", "true", ".nan"):
        with pytest.raises(ConfigError, match=r"driver\.deadman_s"):
            FakeDriver(load_robot_config("spot", [f"driver.deadman_s={bad}"]))
    with pytest.raises(ConfigError, match=r"driver\.watchdog"):
        FakeDriver(load_robot_config("spot", ["driver.watchdog=3"]))


def test_watchdog_thread_stops_a_silent_robot() -> None:
    cfg = load_robot_config("jackal", ["driver.deadman_s=0.1", "driver.watchdog=true"])
    with FakeDriver(cfg) as drv:
        drv.send(Command(1.0))
        deadline = time.monotonic() + 2.0
        while drv.stats.deadman_stops == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.1)
        assert drv.stats.deadman_stops == 1
        assert drv.sent == [Command(1.0), STOP]
        thread = drv._watchdog_thread
        assert thread is not None and thread.is_alive()
    assert not thread.is_alive()


# ======================================================================================= close / errors
def test_close_sends_zero_even_after_an_exception_in_the_block() -> None:
    clock = FakeClock()
    drv = FakeDriver(CONFIGS["jackal"], clock)
    with pytest.raises(RuntimeError, match="planner crashed"), drv:
        drv.send(Command(1.0, 0.0, 0.5))
        raise RuntimeError("planner crashed")
    assert drv.sent[-1] == STOP
    assert drv.calls == ["open", "stop", "close"]
    drv.close()  # idempotent
    assert drv.calls == ["open", "stop", "close"]
    with pytest.raises(DriverError, match="closed"):
        drv.send(Command(1.0))
    with pytest.raises(DriverError):
        drv.open()
    drv.stop()  # harmless on a closed driver
    assert drv.sent[-1] == STOP


def test_a_failing_close_does_not_hide_the_original_exception() -> None:
    drv = FakeDriver(CONFIGS["jackal"], FakeClock())
    with pytest.raises(RuntimeError, match="original"), drv:
        drv.fail_stop = DriverUnavailable("port gone")
        raise RuntimeError("original")
    assert drv.calls[-1] == "close"  # released even though the stop failed
    drv2 = FakeDriver(CONFIGS["jackal"], FakeClock())
    drv2.open()
    drv2.fail_stop = DriverUnavailable("port gone")
    with pytest.raises(DriverUnavailable):
        drv2.close()
    assert drv2.calls[-1] == "close"


def test_never_opened_close_touches_nothing_and_use_before_open_fails() -> None:
    drv = FakeDriver(CONFIGS["jackal"], FakeClock())
    with pytest.raises(DriverError, match="before open"):
        drv.send(Command(1.0))
    with pytest.raises(DriverError, match="before open"):
        drv.read()
    drv.close()
    assert drv.calls == [] and drv.sent == []


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_command_stops_and_is_counted(bad: float) -> None:
    drv, _ = _opened()
    drv.send(Command(1.0))
    drv.send(Command(0.5, 0.0, bad))
    drv.send(Command(bad, 0.0, 0.0))
    assert drv.sent == [Command(1.0), STOP, STOP]
    assert drv.stats.nonfinite == 2 and drv.last_command == STOP
    drv.send(Command(0.3))
    assert drv.sent[-1] == Command(0.3)


def test_error_kinds() -> None:
    assert issubclass(DriverUnavailable, DriverError) and DriverUnavailable.retryable
    assert issubclass(DriverTimeout, DriverError) and DriverTimeout("x").retryable
    assert issubclass(DriverFault, DriverError) and not DriverFault("E-Stop").retryable


def test_read_returns_odometry() -> None:
    drv, clock = _opened()
    odom = drv.read()
    assert isinstance(odom, Odometry) and odom.stamp == clock.t
    with pytest.raises(AttributeError):
        odom.stamp = 0.0  # type: ignore[misc]


# ============================================================================================= registry
def test_registry_finds_loopback_through_the_entry_point() -> None:
    eps = available_drivers()
    assert "loopback" in eps
    assert eps["loopback"].value == "agentd.drivers.loopback:LoopbackDriver"
    assert load_driver("loopback") is LoopbackDriver
    drv = create_driver(CONFIGS["jackal"], FakeClock())
    assert isinstance(drv, LoopbackDriver) and not drv.is_open
    info = {d["name"]: d for d in describe_drivers()}
    assert info["loopback"]["error"] is None and info["loopback"]["doc"]


def test_registry_rejects_unknown_names_listing_the_installed_ones() -> None:
    with pytest.raises(
        UnknownDriverError, match=r"unknown driver 'warp-drive'.*installed drivers:.*loopback"
    ):
        load_driver("warp-drive")
    with pytest.raises(ConfigError):  # the daemon handles it like any config error
        create_driver(load_robot_config("jackal", ["driver.name=warp-drive"]))


def test_cli_drivers_json_lists_loopback(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "agentd.cli", "drivers", "--json"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    names = {d["name"]: d for d in out["drivers"]}
    assert names["loopback"]["target"] == "agentd.drivers.loopback:LoopbackDriver"
    assert names["loopback"]["doc"].startswith("Simulated robot")
    text = subprocess.run(
        [sys.executable, "-m", "agentd.cli", "drivers"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert text.returncode == 0 and "loopback" in text.stdout
