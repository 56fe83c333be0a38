"""The per-robot daemon behind ``agentd start`` (DESIGN.md §1, issue 4).

One process per robot. Every control period (``control_rate_hz``, 40 Hz by default), on a monotonic
clock:

1. read the driver (odometry) and localize: ``exact`` (the driver's pose is the map pose, e.g. the
   loopback driver) or ``odometry`` (the start pose composed with the driver's odometry);
2. publish the robot's own state on ``agentd/<fleet>/<id>/state``;
3. build the :class:`~agentd.agent.Observation` from the neighbour table (fed by Zenoh callbacks);
4. ``decide(observation, memory)`` — the same pure function the simulator calls;
5. send the command to the driver (which clamps it to the robot's limits).

A cycle whose work ends after its deadline is an **overrun** (counted; the loop then re-phases
rather than trying to catch up). Diagnostics (σ per zone, cycle time and gossip latency
percentiles, counters) go on ``…/diag`` a few times a second. Log lines are one JSON object per
*event* (start, goal, arrival, neighbour appeared/lost, driver error, stop), never one per cycle.

**Safety.** SIGINT/SIGTERM, an unrecoverable error and a normal end all leave through the same
path: the driver is closed, which sends zero velocity first; then the Zenoh session is closed. A
driver that reports a retryable error (port gone, timeout) is stopped and retried every
``driver_retry_s`` while the daemon keeps publishing its last pose flagged STALE, so the others
treat it as a static obstacle; a fault (E-Stop, lease lost) ends the daemon. An exception inside
``decide`` stops the robot for that cycle; if it persists for a second the daemon exits.

Exit status (:class:`ExitCode`): 0 stopped on request (signal, or ``exit_on_arrival``), 1 internal
error, 2 bad configuration or arguments, 3 driver unavailable, 4 driver fault, 5 Zenoh failure.
"""

from __future__ import annotations

import enum
import json
import logging
import math
import os
import secrets
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from agentd.agent import PLANNERS, Memory, Observation, RobotSpec, WorldModel, decide
from agentd.comms.gossip import Gossip
from agentd.comms.keys import validate_id
from agentd.comms.neighbours import NeighbourTable
from agentd.comms.session import CommsError, open_session, zenoh_config
from agentd.comms.wire import DiagMsg, GoalMsg, StateMsg
from agentd.core.config import ConfigError, RobotConfig
from agentd.core.geometry import compose
from agentd.core.types import STOP, Command, Pose, RobotState, Twist
from agentd.drivers.base import Driver, DriverError, DriverFault, Odometry

log = logging.getLogger("agentd.daemon")

#: The fleet name when none is given.
DEFAULT_FLEET = "default"
#: A robot parked at its goal runs decide() once every this many cycles (see Daemon._loop).
PARKED_DECIDE_EVERY = 8
#: Cycle intervals (the last this many) that set how long a command is expected to be held.
HOLD_WINDOW = 20
#: Cycle intervals up to this many periods are tolerated; beyond, the speed is capped at
#: max_speed · OVERLOAD_RATIO · period / interval (the overload governor).
OVERLOAD_RATIO = 1.5
#: Upper bound of that expected hold time (s); beyond it the driver's deadman is the safety net.
MAX_HOLD_S = 0.25
#: CPython's GIL switch interval in the daemon (s); see Daemon.run.
GIL_SWITCH_INTERVAL_S = 0.0005
#: Robot kind whose width (+ its margin) sets the narrow-passage rule when zones are derived for a
#: map without a scenario: the same for every robot, so that every robot derives the same zones.
ZONE_RULE_KIND = "jackal"


class ExitCode(enum.IntEnum):
    """Why ``agentd start`` ended (its process exit status)."""

    OK = 0  # stopped on request (SIGINT/SIGTERM) or after arrival with exit_on_arrival
    INTERNAL = 1  # a bug: an exception in the control loop that kept happening
    USAGE = 2  # bad arguments, config, map or Zenoh config
    DRIVER_UNAVAILABLE = 3  # the driver could not be opened
    DRIVER_FAULT = 4  # the robot reported a fault (E-Stop, lease lost): robot stopped
    COMMS = 5  # the Zenoh session could not be opened


# ============================================================================================ events
class JsonLogFormatter(logging.Formatter):
    """One JSON object per log record: ``{"t", "level", "logger", "event"/"msg", ...fields}``."""

    def __init__(self, robot_id: str | None = None) -> None:
        super().__init__()
        self.robot_id = robot_id

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {"t": round(record.created, 6), "level": record.levelname.lower()}
        if self.robot_id:
            out["robot"] = self.robot_id
        out["logger"] = record.name
        fields = getattr(record, "fields", None)
        if isinstance(fields, dict):
            out["event"] = record.getMessage()
            out.update(fields)
        else:
            out["msg"] = record.getMessage()
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return json.dumps(_json_safe(out), default=str, allow_nan=False)


def _json_safe(v: Any) -> Any:
    """``v`` with non-finite floats as None (log lines stay valid JSON)."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    return v


def event(name: str, level: int = logging.INFO, **fields: Any) -> None:
    """Log one structured event (a JSON line with ``--log-format json``)."""
    log.log(level, name, extra={"fields": fields})


def setup_logging(robot_id: str, fmt: str = "json", level: int = logging.INFO) -> None:
    """Log to stderr: one JSON object per line (``json``) or plain text (``text``)."""
    handler = logging.StreamHandler(sys.stderr)
    if fmt == "json":
        handler.setFormatter(JsonLogFormatter(robot_id))
    else:
        handler.setFormatter(logging.Formatter(f"%(asctime)s {robot_id} %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)


# ============================================================================================ world
def load_world(map_name: str | Path, zone_rule_kind: str = ZONE_RULE_KIND) -> WorldModel:
    """The world for ``--map``: a bundled scenario or ``.scenario.yaml`` (its map and zones), else a
    bare map (bundled name or path) with zones derived by DESIGN.md §3's rule for ``zone_rule_kind``.

    Raises ConfigError (with the map's own error message) when neither loads."""
    from agentd.core.config import load_robot_config
    from agentd.sim.scenario import ScenarioError, load_scenario
    from agentd.world import MapError, derive_zones, load_map

    try:
        sc = load_scenario(map_name)
        md, zones = sc.map_data(), tuple(sc.zones)
    except ScenarioError as exc:  # not a scenario: a bare map
        log.debug("not a scenario (%s); loading it as a map", exc)
        try:
            md = load_map(map_name)
        except MapError as err:
            raise ConfigError(f"--map {map_name}: {err}") from None
        zones = ()
    if not zones:  # a bare map, or a scenario without zones: DESIGN.md §3's rule
        rule = load_robot_config(zone_rule_kind)
        zones = tuple(derive_zones(md, rule.footprint.width, rule.planner.obstacle_margin))
    return WorldModel.from_map(md, zones=zones)


# ============================================================================================ settings
@dataclass(frozen=True)
class DaemonSettings:
    """Everything ``agentd start`` was asked to do (validated by :meth:`check`).

    ``start``: the robot's pose in the map frame when the daemon starts (for odometry localization
    the origin of the odometry frame; for the loopback driver where the simulated robot is put).
    ``goal``: (x, y) in the map frame, or None to stand still until one arrives on ``…/goal``.
    """

    robot_id: str
    config: RobotConfig
    start: Pose
    goal: tuple[float, float] | None
    map: str | Path
    fleet: str = DEFAULT_FLEET
    zenoh: str | Path | None = None
    listen: tuple[str, ...] | None = None
    connect: tuple[str, ...] | None = None
    planner: str = "snupi"
    diag_hz: float = 2.0
    exit_on_arrival: bool = False
    driver_retry_s: float = 1.0
    #: How long a driver that cannot be opened yet (a retryable error) is retried at start-up (s).
    open_wait_s: float = 30.0
    stale_after_s: float = 0.5
    #: A robot gone silent is a static obstacle at its last pose for this long, then forgotten.
    #: Long by default: a robot whose daemon died is usually still standing where it stopped.
    forget_after_s: float = 120.0

    def check(self) -> DaemonSettings:
        try:
            validate_id(self.robot_id)
            validate_id(self.fleet, "fleet name")
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        if self.planner not in PLANNERS:
            raise ConfigError(f"unknown planner {self.planner!r}; known: {', '.join(sorted(PLANNERS))}")
        vals = [self.start.x, self.start.y, self.start.theta, *(self.goal or ())]
        if not all(math.isfinite(v) for v in vals):
            raise ConfigError("--start/--goal: coordinates must be finite numbers")
        if not 0 < self.diag_hz <= self.config.control_rate_hz:
            raise ConfigError(f"diag rate must be in (0, control_rate_hz], got {self.diag_hz}")
        if not (self.open_wait_s >= 0 and self.driver_retry_s > 0):
            raise ConfigError("need open_wait_s >= 0 and driver_retry_s > 0")
        if not 0 < self.stale_after_s <= self.forget_after_s:
            raise ConfigError("need 0 < stale_after_s <= forget_after_s")
        return self


@dataclass
class DaemonStats:
    """Counters of one daemon run (published on diag, logged at exit)."""

    cycles: int = 0
    overruns: int = 0
    goal_cycles: int = 0  # cycles since the last new goal (the current mission)
    goal_overruns: int = 0
    decide_errors: int = 0
    driver_errors: int = 0
    goals: int = 0
    arrivals: int = 0
    cycle_ms: list[float] = field(default_factory=list)  # recent work times (ms), bounded
    decide_ms: list[float] = field(default_factory=list)  # recent decide() times (ms), bounded

    def new_mission(self) -> None:
        """A new goal: cycle-time statistics restart (cumulative counters do not)."""
        self.goal_cycles = self.goal_overruns = 0
        self.cycle_ms.clear()
        self.decide_ms.clear()

    def add_cycle(self, ms: float, overrun: bool) -> None:
        self.cycles += 1
        self.overruns += int(overrun)
        self.goal_cycles += 1
        self.goal_overruns += int(overrun)
        self.cycle_ms.append(ms)
        for buf in (self.cycle_ms, self.decide_ms):
            if len(buf) > 4096:
                del buf[:2048]


# ============================================================================================ daemon
class Daemon:
    """One robot's control loop (see the module docstring). Construct, then :meth:`run`.

    ``driver``: an unopened driver (default: the one the robot config names, via the
    ``agentd.drivers`` entry points); the loopback driver is put at ``settings.start``.
    ``clock``: monotonic seconds; ``wall``: wall-clock seconds since the epoch (for stamps).
    """

    def __init__(
        self,
        settings: DaemonSettings,
        *,
        world: WorldModel | None = None,
        driver: Driver | None = None,
        clock: Callable[[], float] = time.monotonic,
        wall: Callable[[], float] = time.time,
    ) -> None:
        self.settings = settings.check()
        self.world = world if world is not None else load_world(settings.map)
        self.spec = RobotSpec(settings.robot_id, settings.config, settings.planner)
        self.clock = clock
        self.wall = wall
        self.period = 1.0 / settings.config.control_rate_hz
        self.stats = DaemonStats()
        self._driver = driver
        self._stop = threading.Event()
        self._stop_reason = "requested"
        self._goal_lock = threading.Lock()
        self._goal: tuple[float, float] | None = settings.goal
        self._goal_new = settings.goal is not None
        self.boot_nonce = secrets.randbits(64)
        self.seq = 0
        self.memory = Memory()
        self.last_command: Command | None = None
        self._gossip: Gossip | None = None
        self._last_timing: tuple[dict[str, float], int] | None = None
        self._check_goal_in_map(settings.goal)

    # ------------------------------------------------------------------------------------ control
    def request_stop(self, reason: str = "requested") -> None:
        """Ask the loop to stop at the end of this cycle (thread- and signal-safe)."""
        self._stop_reason = reason
        self._stop.set()

    @property
    def goal(self) -> tuple[float, float] | None:
        with self._goal_lock:
            return self._goal

    def set_goal(self, goal: GoalMsg | tuple[float, float]) -> None:
        """A new goal (map frame, m); the same goal again is ignored (idempotent re-sends)."""
        xy = (goal.x, goal.y) if isinstance(goal, GoalMsg) else (float(goal[0]), float(goal[1]))
        try:
            self._check_goal_in_map(xy)
        except ConfigError as exc:
            event("goal-refused", logging.WARNING, goal=list(xy), reason=str(exc))
            return
        with self._goal_lock:
            if self._goal == xy:
                return
            self._goal = xy
            self._goal_new = True

    def _check_goal_in_map(self, goal: tuple[float, float] | None) -> None:
        if goal is None:
            return
        b = np.asarray(self.world.walls, dtype=float)
        if len(b) == 0:
            return
        lo = np.minimum(b[:, :2].min(axis=0), b[:, 2:].min(axis=0)) - 1.0
        hi = np.maximum(b[:, :2].max(axis=0), b[:, 2:].max(axis=0)) + 1.0
        if not (lo[0] <= goal[0] <= hi[0] and lo[1] <= goal[1] <= hi[1]):
            raise ConfigError(
                f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is outside the map {self.world.name} "
                f"(x {lo[0]:.1f}..{hi[0]:.1f}, y {lo[1]:.1f}..{hi[1]:.1f})"
            )

    # ---------------------------------------------------------------------------------------- run
    def run(self) -> ExitCode:
        """Run until stopped; returns the exit code. Never leaves the robot moving."""
        s = self.settings
        # Zenoh delivers each sample on its own thread, which needs the GIL; with CPython's default
        # 5 ms switch interval a sample arriving during decide() waits up to 5 ms. 0.5 ms keeps the
        # gossip latency low at a negligible cost to the control loop.
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        try:
            zcfg = zenoh_config(s.zenoh, listen=s.listen, connect=s.connect)
        except ConfigError as exc:
            event("config-error", logging.ERROR, error=str(exc))
            return ExitCode.USAGE
        try:
            session = open_session(zcfg)
        except CommsError as exc:
            event("comms-error", logging.ERROR, error=str(exc))
            return ExitCode.COMMS
        try:
            try:
                driver = self._driver if self._driver is not None else self._create_driver(session)
            except ConfigError as exc:
                event("config-error", logging.ERROR, error=str(exc))
                return ExitCode.USAGE
            return self._run_with(session, driver)
        except Exception:  # a bug: the driver was closed (zero velocity) on the way out
            log.exception("internal error; robot stopped")
            return ExitCode.INTERNAL
        finally:
            try:
                session.close()
            except Exception as exc:  # pragma: no cover - best effort at exit
                log.debug("session close failed: %s", exc)

    def _create_driver(self, session: Any) -> Driver:
        """The robot config's driver; drivers that publish on Zenoh (jackal) share our session."""
        from agentd.drivers.registry import create_driver

        drv = create_driver(self.settings.config, session=session)
        if hasattr(drv, "set_pose") and drv.localization == "exact":
            drv.set_pose(self.settings.start)
        return drv

    def _run_with(self, session: Any, driver: Driver) -> ExitCode:
        s = self.settings
        table = NeighbourTable(
            s.robot_id, s.fleet, stale_after=s.stale_after_s, forget_after=s.forget_after_s, clock=self.clock
        )
        with Gossip(session, s.fleet, s.robot_id, table, on_goal=self.set_goal, wall=self.wall) as gossip:
            self._gossip = gossip
            code = self._open_driver(driver)
            if code is not None:
                return code
            code = ExitCode.INTERNAL
            try:
                event(
                    "started",
                    kind=s.config.kind,
                    driver=s.config.driver.name,
                    map=self.world.name,
                    zones=len(self.world.zones),
                    start=[s.start.x, s.start.y, s.start.theta],
                    goal=list(s.goal) if s.goal else None,
                    rate_hz=s.config.control_rate_hz,
                    fleet=s.fleet,
                    pid=os.getpid(),
                )
                code = self._loop(driver, gossip, table)
            finally:
                last = self._close_driver(driver)
                self._publish_diag(gossip, table)  # the final counters, for observers
                event(
                    "stopped",
                    reason=self._stop_reason,
                    exit=int(code),
                    last_command=last,
                    cycles=self.stats.cycles,
                    overruns=self.stats.overruns,
                    decide_errors=self.stats.decide_errors,
                    driver_errors=self.stats.driver_errors,
                    drops={k: v for k, v in table.counters().items() if v},
                )
            return code

    def _open_driver(self, driver: Driver) -> ExitCode | None:
        """Open the driver; a retryable error (port not there yet, robot booting) is retried every
        ``driver_retry_s`` for up to ``open_wait_s``. None when open, else the exit code."""
        s = self.settings
        deadline = self.clock() + s.open_wait_s
        first = True
        while True:
            try:
                driver.open()
                if not first:
                    event("driver-recovered", phase="open")
                return None
            except ConfigError as exc:  # e.g. credentials missing from the environment
                event("config-error", logging.ERROR, phase="open", error=str(exc))
                return ExitCode.USAGE
            except DriverError as exc:
                if first or not exc.retryable:
                    event(
                        "driver-error", logging.ERROR, phase="open", error=str(exc), kind=type(exc).__name__
                    )
                first = False
                if not exc.retryable:
                    return (
                        ExitCode.DRIVER_FAULT if isinstance(exc, DriverFault) else ExitCode.DRIVER_UNAVAILABLE
                    )
                if self.clock() + s.driver_retry_s > deadline or self._stop.wait(s.driver_retry_s):
                    return ExitCode.DRIVER_UNAVAILABLE

    def _close_driver(self, driver: Driver) -> list[float] | None:
        try:
            driver.close()  # sends zero velocity first
        except DriverError as exc:
            event("driver-error", logging.ERROR, phase="close", error=str(exc))
        lc = driver.last_command
        return None if lc is None else [lc.vx, lc.vy, lc.omega]

    # ------------------------------------------------------------------------------------ the loop
    def _localize(self, odom: Odometry, driver: Driver) -> Pose:
        src = self.settings.config.localization.source
        # 'exact': the driver's pose is the map pose (loopback); 'pose_topic': the driver reads a
        # localization pose topic in the map frame (jackal: driver.pose_topic); 'odometry': the
        # driver's odometry frame starts at the start pose
        if src in ("exact", "pose_topic") or driver.localization == "exact":
            return odom.pose
        return compose(self.settings.start, odom.pose)

    def _loop(self, driver: Driver, gossip: Gossip, table: NeighbourTable) -> ExitCode:
        s = self.settings
        t0 = self.clock()
        deadline = t0 + self.period
        next_diag = t0
        next_retry = t0
        pose = s.start
        twist = Twist()
        driver_ok = True
        decide_failing_since: float | None = None
        known: dict[str, bool] = {}  # neighbour id → stale, for appear/lost events
        was_arrived = False
        last_views: dict[str, tuple[str, ...]] = {}
        intervals: deque[float] = deque(maxlen=HOLD_WINDOW)
        overloaded = False
        prev_start: float | None = None
        while not self._stop.is_set():
            start = self.clock()
            if prev_start is not None:
                intervals.append(start - prev_start)
            prev_start = start
            # how long this cycle's command will probably be held: the period, or longer when the
            # machine has been too slow to keep it; decide() plans speeds that can still stop in
            # the free path over that time, so an overloaded computer makes the robot careful
            hold = min(max(self.period, max(intervals, default=self.period)), MAX_HOLD_S)
            # 1. driver → own pose (while the driver is down, only every driver_retry_s)
            if driver_ok or start >= next_retry:
                try:
                    odom = driver.read()
                    new_pose, new_twist = self._localize(odom, driver), odom.twist
                    if not _finite_motion(new_pose, new_twist):
                        raise _BadOdometry(new_pose, new_twist)
                    pose, twist = new_pose, new_twist
                    if not driver_ok:
                        event("driver-recovered")
                    driver_ok = True
                except DriverFault as exc:
                    event("driver-fault", logging.ERROR, error=str(exc))
                    self._stop_reason = "driver fault"
                    return ExitCode.DRIVER_FAULT
                except (DriverError, _BadOdometry) as exc:
                    if isinstance(exc, _BadOdometry):
                        if driver_ok:
                            event("bad-odometry", logging.ERROR, pose=list(exc.pose), twist=list(exc.twist))
                    elif driver_ok:
                        self._driver_error("read", exc)
                    else:
                        self.stats.driver_errors += 1
                    driver_ok = False
                    next_retry = start + s.driver_retry_s
                    self._safe_stop(driver)
            # the observation's time base is the wall clock, the one the gossiped stamps use (robots
            # keep their clocks synced), so that decide() can age the others' states; the loop's
            # own timing stays on the monotonic clock. Taken after the read: the pose's time.
            now_wall = self.wall()
            own = RobotState(
                s.robot_id,
                pose,
                twist if driver_ok else Twist(),
                self.spec.footprint,
                self.spec.limits.max_speed,
                stamp=now_wall,
                stale=not driver_ok,
            )
            # 2. publish our state
            self.seq += 1
            gossip.publish_state(
                StateMsg.from_robot_state(
                    own, boot_nonce=self.boot_nonce, seq=self.seq, arrived=self.memory.arrived
                )
            )
            # 3. observation from the neighbour table
            others = table.snapshot()
            arrived = table.drain_arrived()
            self._neighbour_events(others, known)
            goal = self._take_goal()
            # 4. decide, 5. command
            # a robot parked at its goal gets zero velocity from decide() whatever it sees (arrival
            # is sticky until a new goal), so decide() runs for it only every PARKED_DECIDE_EVERY
            # cycles, to keep its σ views current for diag
            parked = self.memory.arrived and goal is not None and self.memory.plan_goal == goal
            if driver_ok:
                cmd = STOP
                if not (parked and self.stats.cycles % PARKED_DECIDE_EVERY):
                    obs = Observation(now_wall, own, others, goal, self.spec, self.world, hold, arrived)
                    try:
                        td = time.perf_counter()
                        cmd, self.memory = decide(obs, self.memory)
                        self.stats.decide_ms.append((time.perf_counter() - td) * 1e3)
                        decide_failing_since = None
                    except Exception:
                        self.stats.decide_errors += 1
                        if decide_failing_since is None:
                            decide_failing_since = start
                            log.exception("decide() failed; robot stopped for this cycle")
                        if start - decide_failing_since > 1.0:
                            self._stop_reason = "decide() keeps failing"
                            return ExitCode.INTERNAL
                # overload governor: when the loop cannot keep its rate, the others' states and
                # this command get old; cap the speed in proportion (same curvature) rather than hurry
                slow = OVERLOAD_RATIO * self.period / hold
                if slow < 1.0:
                    cmd = _cap_speed(cmd, slow * self.spec.limits.max_speed)
                    if not overloaded:
                        event("overloaded", logging.WARNING, cycle_ms=hold * 1e3, speed_factor=slow)
                overloaded = slow < 1.0
                try:
                    driver.send(cmd)
                    self.last_command = cmd
                except DriverFault as exc:
                    event("driver-fault", logging.ERROR, error=str(exc))
                    self._stop_reason = "driver fault"
                    return ExitCode.DRIVER_FAULT
                except DriverError as exc:
                    self._driver_error("send", exc)
                    driver_ok = False
                    next_retry = start + s.driver_retry_s
            if self.memory.arrived and not was_arrived and goal is not None:
                self.stats.arrivals += 1
                event("arrived", goal=list(goal), pose=[pose.x, pose.y, pose.theta], elapsed_s=start - t0)
                if s.exit_on_arrival:
                    self.request_stop("arrived")
            was_arrived = self.memory.arrived
            views = getattr(self.memory.priority, "sigma_views", None) or {}
            if start >= next_diag or views != last_views:
                periodic = start >= next_diag
                last_views = dict(views)
                self._publish_diag(gossip, table, full=periodic)
                if periodic:
                    next_diag = start + 1.0 / s.diag_hz
            for problem in table.drain_new_problems():
                event("gossip-dropped", logging.WARNING, problem=problem)
            # cycle accounting
            end = self.clock()
            overrun = end > deadline
            self.stats.add_cycle((end - start) * 1e3, overrun)
            if overrun:
                if self.stats.overruns == 1 or self.stats.overruns % 100 == 0:
                    event(
                        "overrun", logging.WARNING, late_ms=(end - deadline) * 1e3, total=self.stats.overruns
                    )
                deadline = end + self.period  # re-phase rather than bursting to catch up
            else:
                self._stop.wait(max(0.0, deadline - self.clock()))
                deadline += self.period
        return ExitCode.OK

    def _driver_error(self, phase: str, exc: DriverError) -> None:
        self.stats.driver_errors += 1
        event("driver-error", logging.ERROR, phase=phase, error=str(exc), kind=type(exc).__name__)

    def _safe_stop(self, driver: Driver) -> None:
        try:
            driver.stop()
        except DriverError as exc:
            log.debug("stop failed: %s", exc)

    def _take_goal(self) -> tuple[float, float] | None:
        with self._goal_lock:
            goal, new = self._goal, self._goal_new
            self._goal_new = False
        if new and goal is not None:
            self.stats.goals += 1
            self.stats.new_mission()
            if self._gossip is not None:
                self._gossip.latency_ms(clear=True)
            if self.memory.arrived or self.memory.plan_goal is not None:
                self.memory = replace(self.memory, arrived=False, plan=None, plan_goal=None, progress=0)
            event("goal", goal=list(goal))
        return goal

    def _neighbour_events(self, others: tuple[RobotState, ...], known: dict[str, bool]) -> None:
        seen = {o.robot_id: o.stale for o in others}
        for rid, stale in seen.items():
            before = known.get(rid)
            if before is None:
                event("neighbour-new", id=rid, stale=stale)
            elif stale and not before:
                event("neighbour-lost", logging.WARNING, id=rid, pose=_pose_list(others, rid))
            elif before and not stale:
                event("neighbour-back", id=rid)
        for rid in set(known) - set(seen):
            event("neighbour-forgotten", id=rid)
        known.clear()
        known.update(seen)

    def _publish_diag(self, gossip: Gossip, table: NeighbourTable, full: bool = True) -> None:
        """Publish diag. ``full=False`` (a σ change between the periodic diags) reuses the last
        timing statistics: only σ and the counters are current."""
        pm = self.memory.priority
        sigma = dict(getattr(pm, "sigma_views", None) or {})
        if not full and self._last_timing is not None:
            timing, n_lat = self._last_timing
        else:
            timing, n_lat = self._timing(gossip)
            self._last_timing = (timing, n_lat)
        counters = self._counters(gossip, table, n_lat)
        gossip.publish_diag(DiagMsg(self.settings.robot_id, self.wall(), sigma, timing, counters))

    def _timing(self, gossip: Gossip) -> tuple[dict[str, float], int]:
        cyc = np.asarray(self.stats.cycle_ms[-2048:], dtype=float)
        lat = gossip.latency_ms()
        lat = lat[np.isfinite(lat)]
        timing: dict[str, float] = {}
        dec = np.asarray(self.stats.decide_ms[-2048:], dtype=float)
        if len(cyc):
            timing["p50"] = float(np.percentile(cyc, 50))
            timing["p99"] = float(np.percentile(cyc, 99))
        if len(dec):
            timing["decide_p50"] = float(np.percentile(dec, 50))
            timing["decide_p99"] = float(np.percentile(dec, 99))
        if len(lat):
            timing["gossip_p50"] = max(0.0, float(np.percentile(lat, 50)))
            timing["gossip_p99"] = max(0.0, float(np.percentile(lat, 99)))
        return timing, len(lat)

    def _counters(self, gossip: Gossip, table: NeighbourTable, n_lat: int) -> dict[str, int]:
        st = table.stats()
        counters = {
            "cycles": self.stats.cycles,
            "overruns": self.stats.overruns,
            "goal_cycles": self.stats.goal_cycles,
            "goal_overruns": self.stats.goal_overruns,
            "decide_errors": self.stats.decide_errors,
            "driver_errors": self.stats.driver_errors,
            "goals": self.stats.goals,
            "arrived": int(self.memory.arrived),
            "neighbours": len(table),
            "gossip_samples": n_lat,
            "dropped": int(sum(table.counters().values())),
            "goal_errors": gossip.goal_errors,
        }
        counters.update({f"table_{k}": int(v) for k, v in st.items() if isinstance(v, int) and v >= 0})
        return counters


def _cap_speed(cmd: Command, v_max: float) -> Command:
    """``cmd`` with its translational speed at most ``v_max`` (m/s), curvature kept."""
    v = math.hypot(cmd.vx, cmd.vy)
    if v <= v_max:
        return cmd
    f = v_max / v
    return Command(cmd.vx * f, cmd.vy * f, cmd.omega * f)


class _BadOdometry(Exception):
    """Internal: the driver reported a non-finite pose or twist (never gossiped)."""

    def __init__(self, pose: Pose, twist: Twist) -> None:
        super().__init__("non-finite odometry")
        self.pose = (pose.x, pose.y, pose.theta)
        self.twist = (twist.vx, twist.vy, twist.omega)


def _finite_motion(p: Pose, t: Twist) -> bool:
    return all(math.isfinite(v) for v in (p.x, p.y, p.theta, t.vx, t.vy, t.omega))


def _pose_list(others: tuple[RobotState, ...], rid: str) -> list[float] | None:
    for o in others:
        if o.robot_id == rid:
            return [o.pose.x, o.pose.y, o.pose.theta]
    return None


# ============================================================================================ signals
@contextmanager
def stop_on_signals(daemon: Daemon) -> Iterator[None]:
    """SIGINT and SIGTERM ask ``daemon`` to stop (zero velocity, clean exit) while inside the block;
    the previous handlers are restored after it. Main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        daemon.request_stop(signal.Signals(signum).name)

    old = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
