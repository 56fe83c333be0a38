"""The loopback driver: a simulated robot moving in real (or injected) time, with no hardware."""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Any, NamedTuple

from agentd.core.config import ConfigError, RobotConfig
from agentd.core.types import STOP, Command, Pose, Twist
from agentd.sim.kinematics import KinematicState, step

from .base import Clock, Driver, Odometry

#: Longest integration step (s); the simulator's period. Larger gaps are split into equal sub-steps.
MAX_DT = 0.025
#: Commands kept in :attr:`LoopbackDriver.applied`.
HISTORY = 4096


class AppliedCommand(NamedTuple):
    """A command the simulated robot started executing at clock time ``stamp`` (s)."""

    stamp: float
    command: Command


def parse_pose(value: Any, key: str = "driver.start") -> Pose:
    """A pose from ``[x, y, θ]``, ``"x,y,θ"`` or ``{x, y, theta}`` (m, m, rad); ConfigError if not."""
    items: Any = value
    if isinstance(value, Pose):
        return value
    if isinstance(value, str):
        items = [p.strip() for p in value.split(",")]
    elif isinstance(value, dict):
        if set(value) - {"x", "y", "theta"} or not {"x", "y"} <= set(value):
            raise ConfigError(f"{key}: expected keys x, y and optionally theta, got {sorted(value)}")
        items = [value["x"], value["y"], value.get("theta", 0.0)]
    if not isinstance(items, list | tuple) or len(items) not in (2, 3):
        raise ConfigError(f"{key}: expected [x, y, theta], 'x,y,theta' or {{x, y, theta}}, got {value!r}")
    try:
        nums = [float(v) for v in items if not isinstance(v, bool)]
    except (TypeError, ValueError):
        raise ConfigError(f"{key}: not numbers: {value!r}") from None
    if len(nums) != len(items) or not all(math.isfinite(v) for v in nums):
        raise ConfigError(f"{key}: not finite numbers: {value!r}")
    return Pose(nums[0], nums[1], nums[2] if len(nums) == 3 else 0.0)


class LoopbackDriver(Driver):
    """Simulated robot: integrates commands under the robot's limits with the simulator's model.

    Motion is :func:`agentd.sim.kinematics.step`, exactly as in ``agentd run``, over the time the
    clock advanced between calls (gaps longer than 25 ms are split into equal sub-steps of at most
    25 ms). The robot starts at rest at ``driver.start`` (``[x, y, θ]``, default the origin) or at
    :meth:`set_pose`; :meth:`read` returns the exact pose (localization 'exact'). The deadman is
    part of the model: when it fires inside a gap, the robot brakes from the exact deadline on.
    Every command the robot started executing (including each stop) is kept in :attr:`applied`.

    Extra config keys: ``driver.start``, ``driver.history`` (commands kept, default 4096).
    """

    localization = "exact"

    def __init__(self, config: RobotConfig, clock: Clock = time.monotonic) -> None:
        super().__init__(config, clock)
        start = parse_pose(self.options["start"]) if "start" in self.options else Pose(0.0, 0.0, 0.0)
        history = self.options.get("history", HISTORY)
        if isinstance(history, bool) or not isinstance(history, int) or history < 1:
            raise ConfigError(f"driver.history: expected a positive integer, got {history!r}")
        self._state = KinematicState(start, Twist())
        self._cmd: Command = STOP  # the command being executed
        self._t: float | None = None  # clock time the state is integrated up to
        self.applied: deque[AppliedCommand] = deque(maxlen=history)

    # ------------------------------------------------------------------------------------- public
    @property
    def state(self) -> KinematicState:
        """The simulated robot's kinematic state (as of the last call)."""
        return self._state

    def set_pose(self, pose: Pose) -> None:
        """Put the robot at ``pose`` (map frame), at rest; allowed before and after open()."""
        with self._lock:
            self._sync()
            self._state = KinematicState(parse_pose(pose, "pose"), Twist())

    # --------------------------------------------------------------------------------- primitives
    def _open(self) -> None:
        self._t = self.clock()

    def _read(self) -> Odometry:
        assert self._t is not None
        return Odometry(self._state.pose, self._state.twist, self._t)

    def _send(self, cmd: Command) -> None:
        assert self._t is not None
        self._cmd = cmd
        self.applied.append(AppliedCommand(self._t, cmd))

    def _close(self) -> None:
        pass

    def _sync(self) -> None:
        if self._t is None:
            return
        now = self.clock()
        last = self._last_send
        if last is not None and now - last > self.deadman_s:
            # the deadman fired inside this gap: brake from the exact deadline on
            self._integrate_to(max(last + self.deadman_s, self._t))
            self._deadman_check(now)
        self._integrate_to(now)

    # ------------------------------------------------------------------------------------ helpers
    def _integrate_to(self, t: float) -> None:
        assert self._t is not None
        gap = t - self._t
        if gap <= 0:
            return
        n = max(1, math.ceil(gap / MAX_DT - 1e-9))
        dt = gap / n
        s, lim, model, cmd = self._state, self.limits, self.model, self._cmd
        for _ in range(n):
            s = step(s, cmd, lim, model, dt)
        self._state = s
        self._t = t
