"""The neighbour table: the latest validated state of every other robot (DESIGN.md §3, issue 4).

Fed by the daemon's Zenoh callbacks, but Zenoh-free itself so that it is testable: the state
subscriber hands over ``(key, payload)`` with :meth:`NeighbourTable.receive`, the liveliness
subscriber calls :meth:`NeighbourTable.set_alive` (or :meth:`NeighbourTable.on_liveliness` with the
token's key), and the control loop reads :meth:`NeighbourTable.snapshot` once per cycle.

Receive times come from an injected clock (default :func:`time.monotonic`); staleness and
forgetting are judged on the *receiver's* clock, never on the sender's time stamp, so a skewed
sender clock cannot keep a dead robot "fresh". The sender time is kept as ``RobotState.stamp`` for
the planner's extrapolation.

What is accepted, per robot:

* the payload decodes (:func:`agentd.comms.wire.decode_state`), the key is
  ``agentd/<fleet>/<id>/state`` of this fleet, the id in the payload equals the id in the key, and the
  id is not our own;
* within one boot nonce the sequence number strictly increases (``duplicate`` / ``seq-regression``);
* a **new boot nonce** (a restarted daemon) is accepted if its sender time is newer than the last
  accepted message's, or the current boot has gone quiet (silent for more than ``stale_after``, or
  its liveliness token is gone) — a restart with a clock stepped back is not locked out. The
  superseded nonce is retired: late messages of the old boot are dropped (``old-boot``). A new nonce
  with an older sender time while the current boot is live is dropped (``boot-not-newer``).

Every drop is counted per reason (:meth:`~NeighbourTable.counters`) and reported **once per
(reason, robot)** through :meth:`~NeighbourTable.drain_new_problems`, so the daemon logs a garbage
stream once, not per message.

:meth:`~NeighbourTable.snapshot` at time ``now``: a robot heard within ``stale_after`` s and alive
(its token not reported gone) comes out as received; one silent for longer, or whose token is gone,
or that flags itself STALE, comes out ``stale=True`` with zero twist at its last pose (a static
obstacle, never extrapolated); one silent for more than ``forget_after`` s is dropped from the
table. A robot whose liveliness was never reported counts as alive (the state may arrive before the
token's announcement); a token reported gone makes it stale until the token is back, or until a new
boot nonce of that robot is accepted (a restarted daemon declares a new token).

All methods are thread-safe (one lock): Zenoh runs callbacks on its own threads.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Final

from agentd.comms.keys import ForeignKeyError, parse_key, validate_id
from agentd.comms.wire import ERROR_CODES, StateMsg, WireError, decode_state
from agentd.core.types import RobotState, Twist

#: Drop reasons of the table itself (besides the :data:`agentd.comms.wire.ERROR_CODES` of decoding).
TABLE_DROP_REASONS: Final[tuple[str, ...]] = (
    "bad-key",  # not agentd/<our fleet>/<valid id>/state
    "own-id",  # a state published under our own id (ours echoed back, or a duplicate id!)
    "id-mismatch",  # id in the payload differs from the id in the key
    "duplicate",  # same boot nonce and sequence number as the last accepted one
    "seq-regression",  # same boot nonce, older sequence number
    "old-boot",  # a boot nonce that a restart has already superseded
    "boot-not-newer",  # a new boot nonce whose sender time is not newer while the current boot is live
    "table-full",  # more robots than max_robots
)
DROP_REASONS: Final[tuple[str, ...]] = tuple(sorted(ERROR_CODES)) + TABLE_DROP_REASONS

_RETIRED_NONCES: Final = 8
#: The most accepted states kept between two :meth:`NeighbourTable.drain_arrived` calls.
ARRIVED_MAX: Final = 4096


@dataclass(slots=True)
class _Entry:
    msg: StateMsg
    received: float  # receiver clock
    retired: deque[int] = field(default_factory=lambda: deque(maxlen=_RETIRED_NONCES))


def _shorten(s: str, n: int = 80) -> str:
    return s if len(s) <= n else s[: n - 3] + "..."


class NeighbourTable:
    """Latest state per neighbour, validated; see the module docstring for the rules.

    ``own_id``: this robot's id (its states are ignored); ``fleet``: only this fleet's keys count;
    ``stale_after`` / ``forget_after`` (s, receiver clock); ``clock``: the receive-time source;
    ``max_robots`` bounds the table, ``max_problems`` the distinct (reason, robot) problems reported.
    """

    def __init__(
        self,
        own_id: str,
        fleet: str,
        *,
        stale_after: float = 0.5,
        forget_after: float = 10.0,
        clock: Callable[[], float] = time.monotonic,
        max_robots: int = 256,
        max_problems: int = 256,
    ) -> None:
        self.own_id = validate_id(own_id)
        self.fleet = validate_id(fleet, "fleet name")
        if not 0.0 < stale_after <= forget_after:
            raise ValueError(f"need 0 < stale_after ({stale_after}) <= forget_after ({forget_after})")
        self.stale_after = float(stale_after)
        self.forget_after = float(forget_after)
        self._clock = clock
        self._max_robots = int(max_robots)
        self._max_problems = int(max_problems)
        self._lock = threading.Lock()
        self._entries: dict[str, _Entry] = {}
        self._alive: dict[str, bool] = {}
        self._drops: dict[str, int] = dict.fromkeys(DROP_REASONS, 0)
        self._reported: set[tuple[str, str]] = set()
        self._problems: list[str] = []
        self._overflow_noted = False
        self._accepted = 0
        self._restarts = 0
        self._forgotten = 0
        self._arrived: deque[RobotState] = deque(maxlen=ARRIVED_MAX)

    # ------------------------------------------------------------------ feeding

    def receive(
        self, key: object, payload: bytes | bytearray | memoryview, now: float | None = None
    ) -> StateMsg | None:
        """Feed one received state sample. Returns the accepted message, or None if it was dropped
        (counted, and reported once per (reason, robot)). ``now`` defaults to the clock."""
        if now is None:
            now = self._clock()
        try:
            rid = parse_key(key, fleet=self.fleet, kind="state").robot_id
        except ForeignKeyError as e:
            shown = _shorten(key if isinstance(key, str) else str(key))
            return self._drop("bad-key", f"key:{shown}", str(e))
        if rid == self.own_id:
            return self._drop(
                "own-id",
                rid,
                "a state under our own id: another daemon uses the same id, or the subscriber does not "
                "filter our own publications (allowed_origin=REMOTE)",
            )
        try:
            msg = decode_state(payload)
        except WireError as e:
            return self._drop(e.code, rid, e.detail)
        if msg.robot_id != rid:
            return self._drop("id-mismatch", rid, f"payload id {msg.robot_id!r} on the key of {rid!r}")
        with self._lock:
            e = self._entries.get(rid)
            if e is None:
                if len(self._entries) >= self._max_robots:
                    return self._drop_locked(
                        "table-full", rid, f"the table already holds {self._max_robots} robots"
                    )
                self._entries[rid] = _Entry(msg, now)
                self._accepted += 1
                self._arrived.append(msg.to_robot_state())
                return msg
            cur = e.msg
            if msg.boot_nonce == cur.boot_nonce:
                if msg.seq == cur.seq:
                    return self._drop_locked("duplicate", rid, f"sequence {msg.seq} again")
                if msg.seq < cur.seq:
                    return self._drop_locked(
                        "seq-regression", rid, f"sequence {msg.seq} after {cur.seq} within one boot"
                    )
            elif msg.boot_nonce in e.retired:
                return self._drop_locked(
                    "old-boot", rid, f"a late message of boot {msg.boot_nonce:#x}, superseded by a restart"
                )
            else:
                quiet = (now - e.received) > self.stale_after or self._alive.get(rid) is False
                if not (msg.stamp > cur.stamp or quiet):
                    return self._drop_locked(
                        "boot-not-newer",
                        rid,
                        f"new boot {msg.boot_nonce:#x} with sender time {msg.stamp:.6f} not after "
                        f"{cur.stamp:.6f} of the live boot {cur.boot_nonce:#x}",
                    )
                e.retired.append(cur.boot_nonce)
                self._restarts += 1
                if self._alive.get(rid) is False:
                    del self._alive[rid]  # the old process's token; the new one announces its own
            e.msg = msg
            e.received = now
            self._accepted += 1
            self._arrived.append(msg.to_robot_state())
            return msg

    def set_alive(self, robot_id: str, alive: bool) -> None:
        """Liveliness of ``robot_id`` (token announced: True; gone: False). Gone → stale at once."""
        if robot_id == self.own_id:
            return
        with self._lock:
            if robot_id not in self._alive and len(self._alive) >= 4 * self._max_robots:
                return
            self._alive[robot_id] = bool(alive)

    def on_liveliness(self, key: object, alive: bool) -> bool:
        """:meth:`set_alive` from a token's key ``agentd/<fleet>/<id>/alive``; a foreign key is
        ignored (returns False)."""
        try:
            rid = parse_key(key, fleet=self.fleet, kind="alive").robot_id
        except ForeignKeyError:
            return False
        self.set_alive(rid, alive)
        return True

    # ------------------------------------------------------------------ reading

    def snapshot(self, now: float | None = None) -> tuple[RobotState, ...]:
        """The neighbours at ``now`` (default: the clock), sorted by id; forgets the long-silent ones."""
        if now is None:
            now = self._clock()
        out: list[RobotState] = []
        with self._lock:
            for rid in list(self._entries):
                e = self._entries[rid]
                age = now - e.received
                if age > self.forget_after:
                    del self._entries[rid]
                    if self._alive.get(rid) is False:
                        del self._alive[rid]
                    self._forgotten += 1
                    continue
                m = e.msg
                if age > self.stale_after or self._alive.get(rid) is False or m.stale:
                    out.append(
                        RobotState(rid, m.pose, Twist(), m.footprint, m.max_speed, stamp=m.stamp, stale=True)
                    )
                else:
                    out.append(m.to_robot_state())
        out.sort(key=lambda s: s.robot_id)
        return tuple(out)

    def drain_arrived(self) -> tuple[RobotState, ...]:
        """Every state accepted since the last call, in order of arrival (at most ``ARRIVED_MAX``,
        the newest), and forget them: ``Observation.arrived``, so that a cycle that received two
        states of a robot judges it at the common stamp from the one of that stamp
        (``agentd.priority.align``) rather than only from the newer."""
        with self._lock:
            out = tuple(self._arrived)
            self._arrived.clear()
        return out

    def latest(self, robot_id: str) -> StateMsg | None:
        """The last accepted message of ``robot_id`` (regardless of staleness), or None."""
        with self._lock:
            e = self._entries.get(robot_id)
            return None if e is None else e.msg

    def __len__(self) -> int:
        with self._lock:
            return len(self._entries)

    def counters(self) -> dict[str, int]:
        """Dropped messages per reason (every reason of :data:`DROP_REASONS`, zeros included)."""
        with self._lock:
            return dict(self._drops)

    def stats(self) -> dict[str, int]:
        """Accepted messages, accepted restarts, forgotten robots, robots in the table, drops in all."""
        with self._lock:
            return {
                "accepted": self._accepted,
                "restarts": self._restarts,
                "forgotten": self._forgotten,
                "robots": len(self._entries),
                "dropped": sum(self._drops.values()),
            }

    def drain_new_problems(self) -> list[str]:
        """Problems first seen since the last call, one line per new (reason, robot), for logging."""
        with self._lock:
            out, self._problems = self._problems, []
            return out

    # ------------------------------------------------------------------ internals

    def _drop(self, reason: str, robot: str, detail: str) -> None:
        with self._lock:
            return self._drop_locked(reason, robot, detail)

    def _drop_locked(self, reason: str, robot: str, detail: str) -> None:
        self._drops[reason] = self._drops.get(reason, 0) + 1
        k = (reason, robot)
        if k in self._reported:
            return None
        if len(self._reported) >= self._max_problems:
            if not self._overflow_noted:
                self._overflow_noted = True
                self._problems.append(
                    f"more than {self._max_problems} distinct state problems: new ones are only counted"
                )
            return None
        self._reported.add(k)
        self._problems.append(
            f"dropped state from {robot!r}: {reason}: {detail} (further {reason!r} drops from {robot!r} "
            "are only counted)"
        )
        return None
