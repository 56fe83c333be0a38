"""The Spot driver (drivers/spot.py) against a fake robot at the gRPC channel.

Everything above the channel is the real SDK: the real RobotCommandBuilder protobufs, the real
RobotCommandClient (lease wallet, conversion of end_time to the robot's clock, status → exception
mapping), LeaseClient + LeaseKeepAlive, EstopClient (+ EstopEndpoint/EstopKeepAlive), PowerClient
with power_on_motors, RobotStateClient, blocking_stand/blocking_sit. :class:`FakeSpot` answers each
RPC with a real response protobuf (serialized and parsed like on the wire), records every request,
and can answer with error statuses or raise gRPC errors, which the SDK turns into its own exceptions.
Timing assertions use generous bounds (a loaded 2-core machine); every wait has a hard timeout.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import itertools
import json
import logging
import math
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import grpc
import pytest
from bosdyn.api import basic_command_pb2 as basic_pb2
from bosdyn.api import (
    estop_pb2,
    geometry_pb2,
    header_pb2,
    lease_pb2,
    power_pb2,
    robot_command_pb2,
    robot_state_pb2,
)
from bosdyn.api.spot import robot_command_pb2 as spot_command_pb2
from bosdyn.client.auth import InvalidLoginError
from bosdyn.client.estop import EstopClient
from bosdyn.client.lease import LeaseClient, LeaseWallet
from bosdyn.client.power import PowerClient
from bosdyn.client.robot_command import RobotCommandClient
from bosdyn.client.robot_state import RobotStateClient
from bosdyn.util import RobotTimeConverter, now_sec, sec_to_nsec, seconds_to_timestamp

from agentd.core.config import ConfigError, RobotConfig, load_robot_config
from agentd.core.types import Command
from agentd.drivers import DriverError, DriverFault, DriverTimeout, DriverUnavailable, clamp_command
from agentd.drivers.registry import available_drivers, load_driver
from agentd.drivers.spot import ENV_PASSWORD, ENV_USERNAME, SpotDriver

ROOT = Path(__file__).resolve().parents[1]
ENV = {ENV_USERNAME: "user", ENV_PASSWORD: "secret-pw"}
HARD_TIMEOUT = 5.0  # s: no wait in these tests lasts longer
SKEW_S = 1234.5  # robot clock ahead of the local clock (s): end times must be converted

log = logging.getLogger("fake-spot")


# ========================================================================================== fakes
class FakeRpcError(grpc.RpcError):
    """What grpc raises when the robot cannot be reached or does not answer in time."""

    def __init__(self, code: grpc.StatusCode, details: str = "", debug: str = "") -> None:
        super().__init__(details)
        self._code, self._details, self._debug = code, details, debug

    def code(self) -> grpc.StatusCode:
        return self._code

    def details(self) -> str:
        return self._details

    def debug_error_string(self) -> str:
        return self._debug


UNREACHABLE = FakeRpcError(grpc.StatusCode.UNAVAILABLE, "failed to connect", "Connect Failed")
DEADLINE = FakeRpcError(grpc.StatusCode.DEADLINE_EXCEEDED, "Deadline Exceeded", "")


@dataclass(frozen=True)
class Call:
    """One request the fake robot received: local monotonic and robot time, method, request."""

    t: float
    robot_t: float
    method: str
    request: Any


def _ok(resp: Any) -> Any:
    resp.header.error.code = header_pb2.CommonError.CODE_OK
    return resp


class FakeSpot:
    """A robot at the far end of the gRPC channel. Mutate the public fields to inject faults."""

    def __init__(self, skew_s: float = SKEW_S) -> None:
        self.skew_s = skew_s
        self.lock = threading.Lock()
        self.calls: list[Call] = []
        self.motors_on = False
        self.posture = "sitting"
        self.estop_endpoints: list[estop_pb2.EstopEndpoint] = [
            estop_pb2.EstopEndpoint(role="PDB_rooted", name="tablet", unique_id="tablet-1")
        ]
        self.estop_level = estop_pb2.ESTOP_LEVEL_NONE
        self.estop_engaged_in_state = False  # robot state reports a (hardware) E-Stop
        self.lease_claimed = False  # the tablet holds the body lease
        self.lease_revoked = False  # the tablet took the lease while we held it
        self.command_status = robot_command_pb2.RobotCommandResponse.STATUS_OK
        self.raise_on: dict[str, grpc.RpcError] = {}  # method → error raised by the channel
        self.credentials = (ENV[ENV_USERNAME], ENV[ENV_PASSWORD])
        self.pose = (0.0, 0.0, 0.0)  # body in odom: x, y (m), yaw (rad)
        self.velocity_odom = (0.0, 0.0, 0.0)  # body velocity in odom: vx, vy (m/s), wz (rad/s)
        self._ids = itertools.count(1)
        self._kinds: dict[int, str] = {}
        self.events: list[str] = []  # authenticate, time sync, time sync stopped

    # --------------------------------------------------------------------------- recording
    def robot_now(self) -> float:
        return now_sec() + self.skew_s

    def commands(self) -> list[Call]:
        with self.lock:
            return [c for c in self.calls if c.method == "RobotCommand"]

    def velocity_commands(self) -> list[Call]:
        return [c for c in self.commands() if kind_of(c.request.command) == "velocity"]

    def kinds(self) -> list[str]:
        return [kind_of(c.request.command) for c in self.commands()]

    def methods(self) -> list[str]:
        with self.lock:
            return [c.method for c in self.calls]

    def wait_for(self, pred: Callable[[], bool], timeout: float = HARD_TIMEOUT) -> None:
        end = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout} s; calls: {self.methods()[-20:]}")
            time.sleep(0.005)

    # ------------------------------------------------------------------------------ server
    def handle(self, method: str, request: Any) -> Any:
        name = method.rsplit("/", 1)[-1]
        with self.lock:
            self.calls.append(Call(time.monotonic(), self.robot_now(), name, request))
            err = self.raise_on.get(name)
        if err is not None:
            raise err
        return _ok(getattr(self, f"_rpc_{name}")(request))

    def _rpc_RobotCommand(self, req: Any) -> Any:
        resp = robot_command_pb2.RobotCommandResponse()
        if self.lease_revoked:
            resp.lease_use_result.status = lease_pb2.LeaseUseResult.STATUS_REVOKED
            resp.lease_use_result.attempted_lease.CopyFrom(req.lease)
            return resp
        resp.lease_use_result.status = lease_pb2.LeaseUseResult.STATUS_OK
        resp.lease_use_result.attempted_lease.CopyFrom(req.lease)
        if self.command_status != robot_command_pb2.RobotCommandResponse.STATUS_OK:
            resp.status = self.command_status
            return resp
        kind = kind_of(req.command)
        if kind != "safe_power_off" and not self.motors_on:
            resp.status = robot_command_pb2.RobotCommandResponse.STATUS_NOT_POWERED_ON
            return resp
        if kind in ("stand", "sit"):
            self.posture = "standing" if kind == "stand" else "sitting"
        if kind == "safe_power_off":
            self.posture, self.motors_on = "sitting", False
        resp.status = robot_command_pb2.RobotCommandResponse.STATUS_OK
        resp.robot_command_id = next(self._ids)
        self._kinds[resp.robot_command_id] = kind
        return resp

    def _rpc_RobotCommandFeedback(self, req: Any) -> Any:
        resp = robot_command_pb2.RobotCommandFeedbackResponse()
        kind = self._kinds.get(req.robot_command_id)
        mob = resp.feedback.synchronized_feedback.mobility_command_feedback
        mob.status = basic_pb2.RobotCommandFeedbackStatus.STATUS_PROCESSING
        if kind == "stand":
            mob.stand_feedback.status = basic_pb2.StandCommand.Feedback.STATUS_IS_STANDING
        elif kind == "sit":
            mob.sit_feedback.status = basic_pb2.SitCommand.Feedback.STATUS_IS_SITTING
        return resp

    def _rpc_AcquireLease(self, req: Any) -> Any:
        resp = lease_pb2.AcquireLeaseResponse()
        if self.lease_claimed:
            resp.status = lease_pb2.AcquireLeaseResponse.STATUS_RESOURCE_ALREADY_CLAIMED
            resp.lease_owner.client_name = "tablet"
            return resp
        resp.status = lease_pb2.AcquireLeaseResponse.STATUS_OK
        resp.lease.CopyFrom(lease_pb2.Lease(resource=req.resource, epoch="epoch-1", sequence=[1]))
        return resp

    def _rpc_RetainLease(self, req: Any) -> Any:
        resp = lease_pb2.RetainLeaseResponse()
        resp.lease_use_result.status = (
            lease_pb2.LeaseUseResult.STATUS_REVOKED
            if self.lease_revoked
            else lease_pb2.LeaseUseResult.STATUS_OK
        )
        resp.lease_use_result.attempted_lease.CopyFrom(req.lease)
        return resp

    def _rpc_ReturnLease(self, req: Any) -> Any:
        return lease_pb2.ReturnLeaseResponse(status=lease_pb2.ReturnLeaseResponse.STATUS_OK)

    def _rpc_GetEstopSystemStatus(self, req: Any) -> Any:
        resp = estop_pb2.GetEstopSystemStatusResponse()
        resp.status.stop_level = self.estop_level
        for ep in self.estop_endpoints:
            resp.status.endpoints.add(endpoint=ep, stop_level=self.estop_level)
        return resp

    def _rpc_GetEstopConfig(self, req: Any) -> Any:
        resp = estop_pb2.GetEstopConfigResponse()
        resp.active_config.unique_id = "config-1"
        resp.active_config.endpoints.extend(self.estop_endpoints)
        return resp

    def _rpc_SetEstopConfig(self, req: Any) -> Any:
        resp = estop_pb2.SetEstopConfigResponse()
        if self.motors_on:
            resp.status = estop_pb2.SetEstopConfigResponse.STATUS_MOTORS_ON
            return resp
        resp.status = estop_pb2.SetEstopConfigResponse.STATUS_SUCCESS
        resp.active_config.CopyFrom(req.config)
        resp.active_config.unique_id = "config-2"
        for i, ep in enumerate(resp.active_config.endpoints):
            ep.unique_id = f"own-{i}"
        self.estop_endpoints = list(resp.active_config.endpoints)
        self.estop_level = estop_pb2.ESTOP_LEVEL_CUT  # a new configuration starts stopped
        return resp

    def _rpc_RegisterEstopEndpoint(self, req: Any) -> Any:
        resp = estop_pb2.RegisterEstopEndpointResponse(
            status=estop_pb2.RegisterEstopEndpointResponse.STATUS_SUCCESS
        )
        resp.new_endpoint.CopyFrom(req.new_endpoint)
        resp.new_endpoint.unique_id = "own-0"
        return resp

    def _rpc_EstopCheckIn(self, req: Any) -> Any:
        self.estop_level = req.stop_level
        return estop_pb2.EstopCheckInResponse(status=estop_pb2.EstopCheckInResponse.STATUS_OK, challenge=42)

    def _rpc_DeregisterEstopEndpoint(self, req: Any) -> Any:
        return estop_pb2.DeregisterEstopEndpointResponse(
            status=estop_pb2.DeregisterEstopEndpointResponse.STATUS_SUCCESS
        )

    def _rpc_PowerCommand(self, req: Any) -> Any:
        resp = power_pb2.PowerCommandResponse()
        if self.estop_level != estop_pb2.ESTOP_LEVEL_NONE:
            resp.status = power_pb2.STATUS_ESTOPPED
            return resp
        if req.request == power_pb2.PowerCommandRequest.REQUEST_ON_MOTORS:
            self.motors_on = True
        elif req.request == power_pb2.PowerCommandRequest.REQUEST_OFF_MOTORS:
            self.motors_on = False
        resp.status = power_pb2.STATUS_SUCCESS
        return resp

    def _rpc_GetRobotState(self, req: Any) -> Any:
        resp = robot_state_pb2.RobotStateResponse()
        st = resp.robot_state
        st.power_state.motor_power_state = (
            robot_state_pb2.PowerState.STATE_ON if self.motors_on else robot_state_pb2.PowerState.STATE_OFF
        )
        st.estop_states.add(
            name="hardware_estop",
            type=robot_state_pb2.EStopState.TYPE_HARDWARE,
            state=(
                robot_state_pb2.EStopState.STATE_ESTOPPED
                if self.estop_engaged_in_state
                else robot_state_pb2.EStopState.STATE_NOT_ESTOPPED
            ),
        )
        ks = st.kinematic_state
        ks.acquisition_timestamp.CopyFrom(seconds_to_timestamp(self.robot_now()))
        x, y, yaw = self.pose
        edges = ks.transforms_snapshot.child_to_parent_edge_map
        edges["odom"].parent_frame_name = ""
        body = edges["body"]
        body.parent_frame_name = "odom"
        body.parent_tform_child.position.CopyFrom(geometry_pb2.Vec3(x=x, y=y, z=0.5))
        body.parent_tform_child.rotation.CopyFrom(
            geometry_pb2.Quaternion(w=math.cos(yaw / 2), x=0.0, y=0.0, z=math.sin(yaw / 2))
        )
        vx, vy, wz = self.velocity_odom
        ks.velocity_of_body_in_odom.linear.CopyFrom(geometry_pb2.Vec3(x=vx, y=vy, z=0.0))
        ks.velocity_of_body_in_odom.angular.CopyFrom(geometry_pb2.Vec3(x=0.0, y=0.0, z=wz))
        return resp


def kind_of(cmd: robot_command_pb2.RobotCommand) -> str:
    """What a RobotCommand asks for: velocity, stop, stand, sit, safe_power_off, …"""
    if cmd.HasField("full_body_command"):
        which = cmd.full_body_command.WhichOneof("command")
        return {"stop_request": "stop", "safe_power_off_request": "safe_power_off"}.get(which, which)
    mob = cmd.synchronized_command.mobility_command
    which = mob.WhichOneof("command")
    return {"se2_velocity_request": "velocity", "stand_request": "stand", "sit_request": "sit"}.get(
        which, which
    )


class _Call:
    """A unary-unary callable of the fake channel: real serialization both ways."""

    def __init__(self, spot: FakeSpot, method: str, ser: Any, deser: Any) -> None:
        self._spot, self._method, self._ser, self._deser = spot, method.encode(), ser, deser
        self._name = method

    def __call__(self, request: Any, timeout: float | None = None, **kwargs: Any) -> Any:
        wire = self._ser(request)
        response = self._spot.handle(self._name, type(request).FromString(wire))
        return self._deser(response.SerializeToString())

    def future(self, request: Any, timeout: float | None = None, **kwargs: Any) -> concurrent.futures.Future:
        fut: concurrent.futures.Future = concurrent.futures.Future()
        try:
            fut.set_result(self(request, timeout))
        except grpc.RpcError as exc:
            fut.set_exception(exc)
        return fut


class FakeChannel:
    """Stands in for a grpc.Channel: the SDK's generated stubs are built on it."""

    def __init__(self, spot: FakeSpot) -> None:
        self.spot = spot

    def unary_unary(
        self, method: str, request_serializer: Any = None, response_deserializer: Any = None, **kw: Any
    ):
        return _Call(self.spot, method, request_serializer, response_deserializer)

    unary_stream = stream_unary = stream_stream = unary_unary


class FakeTimeSync:
    """The time-sync thread: established at once, with a fixed clock skew."""

    def __init__(self, spot: FakeSpot) -> None:
        self.spot = spot
        self.has_established_time_sync = True
        self.clock_identifier = "fake-spot-clock"

    @property
    def endpoint(self) -> FakeTimeSync:
        return self

    def wait_for_sync(self, timeout_sec: float = 3.0) -> None:
        self.spot.events.append("wait_for_sync")

    def get_robot_time_converter(self) -> RobotTimeConverter:
        return RobotTimeConverter(sec_to_nsec(self.spot.skew_s))


class FakeRobot:
    """bosdyn.client.robot.Robot's surface: its real SDK clients are wired to the fake channel."""

    SERVICES: ClassVar[dict[str, type]] = {
        RobotCommandClient.default_service_name: RobotCommandClient,
        LeaseClient.default_service_name: LeaseClient,
        EstopClient.default_service_name: EstopClient,
        RobotStateClient.default_service_name: RobotStateClient,
        PowerClient.default_service_name: PowerClient,
    }

    def __init__(self, spot: FakeSpot, hostname: str, client_name: str) -> None:
        self.spot, self.hostname, self.client_name = spot, hostname, client_name
        self.request_processors: list[Any] = []
        self.response_processors: list[Any] = []
        self.logger = logging.getLogger("fake-spot.robot")
        self.lease_wallet = LeaseWallet()
        self.executor = None
        self.time_sync = FakeTimeSync(spot)
        self.authenticated = False

    def authenticate(self, username: str, password: str, timeout: float | None = None) -> None:
        self.spot.events.append("authenticate")
        if (username, password) != self.spot.credentials:
            raise InvalidLoginError(robot_state_pb2.RobotStateResponse(), "invalid login")
        self.authenticated = True

    def ensure_client(self, service_name: str) -> Any:
        assert self.authenticated, "ensure_client before authenticate"
        client = self.SERVICES[service_name]()
        client.channel = FakeChannel(self.spot)
        client.update_from(self)
        return client

    def stop_time_sync(self) -> None:
        self.spot.events.append("stop_time_sync")


# ======================================================================================= fixtures
def spot_config(**driver: Any) -> RobotConfig:
    """The bundled spot kind with driver: spot and the given driver keys."""
    data = load_robot_config("spot").model_dump(mode="json")
    data["localization"] = {"source": "odometry"}
    data["driver"] = {"name": "spot", "hostname": "192.168.80.3", **driver}
    return RobotConfig.model_validate(data)


def make_driver(spot: FakeSpot, environ: dict[str, str] | None = None, **driver: Any) -> SpotDriver:
    return SpotDriver(
        spot_config(**driver),
        robot_factory=lambda host, name: FakeRobot(spot, host, name),
        environ=ENV if environ is None else environ,
    )


@pytest.fixture(autouse=True)
def no_threads_left() -> Iterator[None]:
    """Every test leaves no re-send loop or SDK keep-alive thread running."""
    yield
    end = time.monotonic() + HARD_TIMEOUT
    while True:
        left = [
            t.name for t in threading.enumerate() if "agentd-spot" in t.name or "_periodic_check_in" in t.name
        ]
        if not left or time.monotonic() > end:
            break
        time.sleep(0.01)
    assert left == []


@pytest.fixture
def spot() -> FakeSpot:
    return FakeSpot()


@pytest.fixture
def opened(spot: FakeSpot) -> Iterator[SpotDriver]:
    drv = make_driver(spot)
    drv.open()
    try:
        yield drv
    finally:
        with contextlib.suppress(DriverError):
            drv.close()
        assert drv._thread is None


def vel(call: Call) -> tuple[float, float, float]:
    v = call.request.command.synchronized_command.mobility_command.se2_velocity_request.velocity
    return (v.linear.x, v.linear.y, v.angular)


def end_time(call: Call) -> float:
    ts = call.request.command.synchronized_command.mobility_command.se2_velocity_request.end_time
    return ts.seconds + ts.nanos * 1e-9


# ========================================================================================== tests
def test_open_sequence_follows_the_sdk_order(spot: FakeSpot, opened: SpotDriver) -> None:
    assert spot.events[:2] == ["authenticate", "wait_for_sync"]
    methods = spot.methods()
    order = [
        methods.index(m) for m in ("GetEstopSystemStatus", "AcquireLease", "PowerCommand", "RobotCommand")
    ]
    assert order == sorted(order)
    assert spot.kinds()[0] == "stand" and spot.motors_on and spot.posture == "standing"
    assert opened.is_open and opened.localization == "odometry"


def test_velocity_commands_are_the_clamped_command_with_a_speed_cap(
    spot: FakeSpot, opened: SpotDriver
) -> None:
    lim = opened.limits
    for cmd in (Command(0.3, -0.1, 0.2), Command(5.0, 5.0, -9.0), Command(-2.0, 0.0, 3.0)):
        n = len(spot.velocity_commands())
        opened.send(cmd)
        spot.wait_for(lambda n=n: len(spot.velocity_commands()) > n)
        got = vel(spot.velocity_commands()[-1])
        want = clamp_command(cmd, lim, opened.model)
        assert got == pytest.approx((want.vx, want.vy, want.omega), abs=1e-12)
        assert abs(got[0]) <= lim.max_speed and abs(got[1]) <= lim.max_lateral_speed
        assert math.hypot(got[0], got[1]) <= lim.max_speed + 1e-12 and abs(got[2]) <= lim.max_omega
    req = spot.velocity_commands()[-1].request.command.synchronized_command.mobility_command
    assert req.se2_velocity_request.se2_frame_name == "body"
    params = spot_command_pb2.MobilityParams()
    assert req.params.Unpack(params)
    assert params.vel_limit.max_vel.linear.x == lim.max_speed
    assert params.vel_limit.max_vel.linear.y == lim.max_lateral_speed
    assert params.vel_limit.max_vel.angular == lim.max_omega
    assert params.vel_limit.min_vel.linear.x == -lim.max_speed
    assert spot.velocity_commands()[-1].request.lease.resource == "body"  # the wallet's lease
    assert spot.velocity_commands()[-1].request.clock_identifier == "fake-spot-clock"  # time-synced


def test_end_time_is_in_robot_time_at_most_0_6_s_ahead(spot: FakeSpot, opened: SpotDriver) -> None:
    opened.send(Command(0.2, 0.0, 0.0))
    spot.wait_for(lambda: len(spot.velocity_commands()) >= 3)
    for call in spot.velocity_commands():
        ahead = end_time(call) - call.robot_t  # robot clock, as received
        assert 0.3 < ahead <= 0.6 + 1e-6, ahead  # converted with the skew, and never beyond 0.6 s


def test_resent_at_least_3_hz_while_commanded(spot: FakeSpot) -> None:
    drv = make_driver(spot, deadman_s=1.0)
    with drv:
        t0 = time.monotonic()
        drv.send(Command(0.4, 0.0, 0.0))  # once: the re-send loop does the rest
        time.sleep(0.95)
        calls = [c for c in spot.velocity_commands() if c.t >= t0 and c.t <= t0 + 0.95]
        assert all(vel(c) == pytest.approx((0.4, 0.0, 0.0)) for c in calls)
        assert len(calls) >= 3, len(calls)  # ≥ 3 Hz over the window (5 Hz nominal)
        gaps = [b.t - a.t for a, b in itertools.pairwise(calls)]
        assert max(gaps) < 0.6, gaps  # a command never expires before the next one arrives
        assert statistics.median(gaps) == pytest.approx(0.2, abs=0.1)


def test_fast_sends_are_rate_limited(spot: FakeSpot, opened: SpotDriver) -> None:
    t0 = time.monotonic()
    for i in range(40):  # 40 Hz of changing commands for 1 s
        opened.send(Command(0.01 * i, 0.0, 0.0))
        time.sleep(0.025)
    elapsed = time.monotonic() - t0
    n = len([c for c in spot.velocity_commands() if c.t >= t0])
    assert 5 <= n <= opened.spot.max_rate_hz * elapsed + 2, n
    spot.wait_for(lambda: vel(spot.velocity_commands()[-1])[0] == pytest.approx(0.39))  # latest wins


def test_deadman_sends_an_explicit_stop_in_time(spot: FakeSpot, opened: SpotDriver) -> None:
    opened.send(Command(0.5, 0.0, 0.0))
    t_send = time.monotonic()
    spot.wait_for(lambda: "stop" in spot.kinds()[1:], timeout=opened.deadman_s + HARD_TIMEOUT)
    stop = next(c for c in spot.commands()[1:] if kind_of(c.request.command) == "stop")
    latency = stop.t - t_send
    assert opened.deadman_s <= latency <= opened.deadman_s + 1.0 / opened.spot.resend_hz, latency
    assert opened.stats.deadman_stops == 1
    time.sleep(0.3)
    assert all(kind_of(c.request.command) != "velocity" for c in spot.commands() if c.t > stop.t)
    opened.send(Command(0.1, 0.0, 0.0))  # the next command resumes
    spot.wait_for(lambda: spot.velocity_commands()[-1].t > stop.t)


def test_lease_lost_is_a_fault_and_a_stop_was_sent(spot: FakeSpot, opened: SpotDriver) -> None:
    opened.send(Command(0.3, 0.0, 0.0))
    spot.wait_for(lambda: len(spot.velocity_commands()) >= 1)
    stops = opened.stop_rpcs
    spot.lease_revoked = True  # the tablet took the lease
    # The stop is tried at once; the SDK's lease wallet then knows the lease is revoked and keeps it
    # from leaving the process (the tablet owns the robot now). The last velocity command that did
    # reach the robot expires by itself at most 0.6 s after it arrived.
    spot.wait_for(lambda: opened.stop_rpcs > stops)
    last = spot.velocity_commands()[-1]
    assert end_time(last) <= last.robot_t + 0.6 + 1e-6
    with pytest.raises(DriverFault, match="lease lost") as info:
        opened.send(Command(0.3, 0.0, 0.0))
    assert not info.value.retryable
    with pytest.raises(DriverFault):  # sticky: never retried
        opened.read()
    n = len(spot.velocity_commands())
    time.sleep(0.4)
    assert len(spot.velocity_commands()) == n


@pytest.mark.parametrize(
    ("status", "name"),
    [
        (robot_command_pb2.RobotCommandResponse.STATUS_BEHAVIOR_FAULT, "BehaviorFaultError"),
        (robot_command_pb2.RobotCommandResponse.STATUS_NOT_POWERED_ON, "NotPoweredOnError"),
    ],
)
def test_estop_and_faults_are_driver_faults_and_a_stop_was_sent(
    spot: FakeSpot, opened: SpotDriver, status: int, name: str
) -> None:
    opened.send(Command(0.3, 0.0, 0.0))
    spot.wait_for(lambda: len(spot.velocity_commands()) >= 1)
    t_fault = time.monotonic()
    spot.command_status = status  # e.g. the E-Stop cut the motors
    spot.wait_for(
        lambda: any(c.t > t_fault and kind_of(c.request.command) == "stop" for c in spot.commands())
    )
    with pytest.raises(DriverFault, match=name):
        opened.send(Command(0.3, 0.0, 0.0))
    n = len(spot.velocity_commands())
    time.sleep(0.4)
    assert len(spot.velocity_commands()) == n
    spot.command_status = robot_command_pb2.RobotCommandResponse.STATUS_OK
    opened.close()
    assert "sit" not in spot.kinds()  # a faulted robot is not driven further, only released
    assert spot.methods()[-1] == "ReturnLease"


def test_estop_in_robot_state_is_a_fault_on_read(spot: FakeSpot, opened: SpotDriver) -> None:
    opened.send(Command(0.3, 0.0, 0.0))
    spot.estop_engaged_in_state = True
    with pytest.raises(DriverFault, match="E-Stop"):
        opened.read()
    assert spot.kinds()[-1] == "stop"
    with pytest.raises(DriverFault):
        opened.send(Command(0.3, 0.0, 0.0))


def test_unreachable_and_timeouts_are_retryable(spot: FakeSpot, opened: SpotDriver) -> None:
    for err, cls in ((UNREACHABLE, DriverUnavailable), (DEADLINE, DriverTimeout)):
        opened.send(Command(0.3, 0.0, 0.0))
        spot.raise_on["RobotCommand"] = err
        t = time.monotonic()
        spot.wait_for(lambda t=t: any(c.t > t for c in spot.commands()))
        time.sleep(0.05)
        with pytest.raises(cls) as info:
            opened.send(Command(0.3, 0.0, 0.0))
        assert info.value.retryable
        del spot.raise_on["RobotCommand"]
        t = time.monotonic()
        opened.send(Command(0.2, 0.0, 0.0))  # retry: works again
        spot.wait_for(lambda t=t: any(c.t > t for c in spot.velocity_commands()))
    with pytest.raises(DriverUnavailable):
        spot.raise_on["GetRobotState"] = UNREACHABLE
        opened.read()
    del spot.raise_on["GetRobotState"]


def test_close_stops_then_sits_then_powers_off_then_returns_the_lease(spot: FakeSpot) -> None:
    drv = make_driver(spot)
    drv.open()
    drv.send(Command(0.3, 0.0, 0.1))
    spot.wait_for(lambda: len(spot.velocity_commands()) >= 1)
    drv.close()
    kinds = spot.kinds()
    tail = kinds[kinds.index("stop") :]
    assert tail == ["stop", "sit", "safe_power_off"], kinds
    assert "velocity" not in tail
    methods = spot.methods()
    assert methods.index("ReturnLease") > max(i for i, m in enumerate(methods) if m == "RobotCommand")
    assert not spot.motors_on and spot.posture == "sitting"
    assert spot.events[-1] == "stop_time_sync" and drv._thread is None
    drv.close()  # idempotent
    with pytest.raises(DriverError):
        drv.send(Command(0.1, 0.0, 0.0))


def test_close_without_sit_or_power_off(spot: FakeSpot) -> None:
    drv = make_driver(spot, sit_on_close=False, power_off_on_close=False, stand_on_open=False)
    drv.open()
    drv.close()
    assert spot.kinds() == ["stop"] and spot.motors_on


def test_odometry_is_relative_to_the_pose_at_open(spot: FakeSpot) -> None:
    spot.pose = (2.0, 1.0, math.pi / 2)  # odom pose at open
    with make_driver(spot) as drv:
        spot.pose = (2.0, 3.0, math.pi)  # moved 2 m along the start heading, turned left 90°
        spot.velocity_odom = (-0.5, 0.0, 0.3)  # moving along odom −x = body forward now
        odom = drv.read()
        assert odom.pose.x == pytest.approx(2.0) and odom.pose.y == pytest.approx(0.0, abs=1e-9)
        assert odom.pose.theta == pytest.approx(math.pi / 2)
        assert odom.twist.vx == pytest.approx(0.5) and odom.twist.vy == pytest.approx(0.0, abs=1e-9)
        assert odom.twist.omega == pytest.approx(0.3)
        assert abs(odom.stamp - time.monotonic()) < 0.5


def test_external_estop_must_be_registered_and_allowing(spot: FakeSpot) -> None:
    spot.estop_endpoints = []
    with pytest.raises(DriverFault, match="no E-Stop endpoint"):
        make_driver(spot).open()
    spot2 = FakeSpot()
    spot2.estop_level = estop_pb2.ESTOP_LEVEL_CUT
    with pytest.raises(DriverFault, match=r"E-Stopped.*tablet"):
        make_driver(spot2).open()
    for s in (spot, spot2):
        assert "AcquireLease" not in s.methods() and not s.motors_on
        assert s.events[-1] == "stop_time_sync"


def test_own_estop_registers_and_keeps_alive(spot: FakeSpot) -> None:
    spot.estop_endpoints = []
    with make_driver(spot, estop="own", estop_timeout_s=3.0) as drv:
        methods = spot.methods()
        assert (
            methods.index("SetEstopConfig")
            < methods.index("RegisterEstopEndpoint")
            < methods.index("AcquireLease")
        )
        assert spot.estop_level == estop_pb2.ESTOP_LEVEL_NONE and spot.motors_on
        ep = spot.estop_endpoints[0]
        assert ep.timeout.seconds == 3 and ep.role == "PDB_rooted"
        assert drv._estop_keepalive is not None
    assert drv._estop_keepalive is None


def test_own_estop_refused_while_motors_on(spot: FakeSpot) -> None:
    spot.motors_on = True
    with pytest.raises(DriverFault, match="motors are on"):
        make_driver(spot, estop="own").open()
    assert "SetEstopConfig" not in spot.methods()


def test_lease_held_by_the_tablet_is_refused_at_open(spot: FakeSpot) -> None:
    spot.lease_claimed = True
    drv = make_driver(spot)
    with pytest.raises(DriverFault, match="held by another client") as info:
        drv.open()
    assert not info.value.retryable and not spot.motors_on and drv._thread is None
    assert not drv.is_open


def test_open_failure_after_power_on_powers_off(spot: FakeSpot) -> None:
    spot.raise_on["RobotCommandFeedback"] = DEADLINE  # the stand never reports
    drv = make_driver(spot, stand_timeout_s=0.3)
    with pytest.raises(DriverTimeout):
        drv.open()
    assert "safe_power_off" in spot.kinds() and not spot.motors_on
    assert spot.methods()[-1] in ("GetRobotState", "ReturnLease")
    assert "ReturnLease" in spot.methods()


@pytest.mark.parametrize("key", ["username", "password"])
def test_credentials_in_config_are_refused(key: str) -> None:
    with pytest.raises(ConfigError, match=f"driver.{key}.*{ENV_USERNAME}.*{ENV_PASSWORD}"):
        SpotDriver(spot_config(**{key: "x"}))


def test_missing_env_credentials_are_a_clear_error(spot: FakeSpot) -> None:
    drv = make_driver(spot, environ={ENV_USERNAME: "user"})
    with pytest.raises(ConfigError, match=ENV_PASSWORD):
        drv.open()
    with pytest.raises(ConfigError, match=f"{ENV_USERNAME} and {ENV_PASSWORD}"):
        make_driver(spot, environ={}).open()
    assert spot.events == [] and spot.calls == []  # nothing was contacted


def test_wrong_credentials_are_a_fault(spot: FakeSpot) -> None:
    spot.credentials = ("user", "other")
    with pytest.raises(DriverFault, match=r"invalid login.*BOSDYN_CLIENT"):
        make_driver(spot).open()


@pytest.mark.parametrize(
    ("driver", "fragment"),
    [
        ({"command_end_s": 0.7}, "command_end_s: must be ≤ 0.6"),
        ({"deadman_s": 0.4, "command_end_s": 0.5}, "≤ driver.deadman_s"),
        ({"resend_hz": 2}, "resend_hz: must be ≥ 3"),
        ({"command_end_s": 0.3, "resend_hz": 3}, "expire between re-sends"),
        ({"estop": "tablet"}, "driver.estop"),
        ({"body_frame": "odom"}, "driver.body_frame"),
        ({"hostname": ""}, "driver.hostname: required"),
        ({"hostnme": "x"}, "driver.hostnme: unknown key"),
        ({"stand_on_open": "yes"}, "driver.stand_on_open"),
    ],
)
def test_bad_options_are_config_errors(driver: dict[str, Any], fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment.replace("(", r"\(")):
        SpotDriver(spot_config(**driver))


def test_entry_point_and_bundled_robot_config() -> None:
    assert available_drivers()["spot"].value == "agentd.drivers.spot:SpotDriver"
    assert load_driver("spot") is SpotDriver
    cfg = load_robot_config(ROOT / "configs" / "robots" / "spot-robot.yaml")
    assert cfg.driver.name == "spot" and cfg.localization.source == "odometry"
    drv = SpotDriver(cfg)
    assert drv.spot.hostname == "192.168.80.3" and drv.spot.estop == "external"
    assert drv.spot.command_end_s <= 0.6 and drv.spot.resend_hz >= 3
    out = subprocess.run(
        [sys.executable, "-m", "agentd.cli", "drivers", "--json"], capture_output=True, text=True, timeout=60
    )
    if out.returncode != 0 or not out.stdout.strip():  # the CLI module may only be an entry point
        out = subprocess.run(["agentd", "drivers", "--json"], capture_output=True, text=True, timeout=60)
    spot = {d["name"]: d for d in json.loads(out.stdout)["drivers"]}["spot"]
    assert spot["error"] is None and "Spot" in spot["doc"]


def test_missing_sdk_is_a_clear_install_hint() -> None:
    code = (
        "import sys; sys.modules['bosdyn'] = None\n"
        "from agentd.drivers.registry import DriverLoadError, load_driver\n"
        "try:\n    load_driver('spot')\nexcept DriverLoadError as e:\n    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "pip install 'agentd[spot]'" in out.stdout, out.stdout + out.stderr


def test_the_real_spot_plans_as_the_simulated_one() -> None:
    # spot-robot.yaml (the bosdyn driver) once kept only the margin of spot.yaml's planner, so the
    # real robot would have missed the settings measured in simulation (line-up, turn lag, ...)
    real = load_robot_config(ROOT / "configs" / "robots" / "spot-robot.yaml")
    sim = load_robot_config(ROOT / "configs" / "robots" / "spot.yaml")
    assert real.planner == sim.planner
    assert real.footprint == sim.footprint and real.limits == sim.limits and real.kinematics == sim.kinematics
    assert sim.planner.line_up_slack is not None
