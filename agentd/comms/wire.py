"""Wire format of agentd's gossip (DESIGN.md §3 "Wire format"). Pure Python, no Zenoh here.

Three payloads, one per key kind of :mod:`agentd.comms.keys`:

* **state** (``agentd/<fleet>/<id>/state``): a fixed little-endian binary layout, below.
* **goal** (``agentd/<fleet>/<id>/goal``): a small fixed binary layout, below.
* **diag** (``agentd/<fleet>/<id>/diag``): compact JSON for observers and tools (``decide`` never
  reads it), at most :data:`DIAG_MAX_BYTES`.

Every decoder validates everything and raises :class:`WireError` — and nothing else, whatever the
bytes — with a short machine-readable ``code`` (one of :data:`ERROR_CODES`) and a human ``detail``.

State message, version 1.0 (``struct`` format :data:`STATE_STRUCT` + the id bytes)
------------------------------------------------------------------------------------

======  ====  =====  =========================================================================
offset  size  type   field
======  ====  =====  =========================================================================
0       2     bytes  magic ``b"aS"`` (0x61 0x53)
2       1     u8     major version (1)
3       1     u8     minor version (0)
4       1     u8     flags: bit 0 ARRIVED (parked at its goal), bit 1 STALE (the sender's own pose
                     is not current, e.g. localization lost: treat it as a static obstacle);
                     bits 2–7 reserved, 0
5       1     u8     n = length of the robot id in bytes (1..64)
6       8     u64    boot nonce (random per daemon start)
14      8     u64    sequence number (strictly increasing within a boot)
22      8     f64    sender wall-clock time, s since the Unix epoch (clocks synced, e.g. chrony)
30      8     f64    x (m, map frame)
38      8     f64    y (m, map frame)
46      8     f64    θ (rad, map frame; sent and received normalized to (−π, π])
54      4     f32    vx (m/s, body frame)
58      4     f32    vy (m/s, body frame)
62      4     f32    ω (rad/s)
66      4     f32    footprint length (m)
70      4     f32    footprint width (m)
74      4     f32    footprint base_link_offset (m)
78      4     f32    max speed (m/s, static capability)
82      n     UTF-8  robot id (``[A-Za-z0-9_-]``, so n characters)
======  ====  =====  =========================================================================

Payload size: exactly ``STATE_FIXED_SIZE + n`` = **82 + n bytes** (84 B for id ``"r1"``, at most
:data:`STATE_MAX_SIZE` = 146 B). Numeric fields sit at fixed offsets; the id goes last.

Why f64 for time and pose but f32 for velocities, footprint and max speed: f32 has a 24-bit
significand, so a Unix time in f32 would have a 128 s step and x = 10⁵ m a 7.8 mm step — f64 keeps
sub-µs and sub-µm. Velocities are bounded by 50 m/s, where f32's relative error of 6·10⁻⁸ is ≤ 3 µm/s,
orders of magnitude below odometry noise; footprint dimensions (≤ 10 m) are exact to < 1 µm. That
saves 28 bytes per message (a quarter of the payload) at no loss that matters.

Validation on receive (and, so nobody sends what others drop, on send): every float finite;
|x|, |y| ≤ 1e5 m; θ any finite value (normalized); hypot(vx, vy) ≤ 50 m/s and |ω| ≤ 50 rad/s;
footprint length and width in (0, 10] m, |base_link_offset| ≤ 10 m; max speed in (0, 20] m/s;
sender time in [0, 1e11] s; the id valid (:func:`agentd.comms.keys.validate_id`). Checking that the
id matches the key and that the sequence moves forward is the receiver's job
(:class:`agentd.comms.neighbours.NeighbourTable`).

Goal message, version 1.0 (:data:`GOAL_STRUCT`, exactly :data:`GOAL_SIZE` = 29 bytes)
--------------------------------------------------------------------------------------

======  ====  =====  ==========================================================
offset  size  type   field
======  ====  =====  ==========================================================
0       2     bytes  magic ``b"aG"`` (0x61 0x47)
2       1     u8     major version (1)
3       1     u8     minor version (0)
4       1     u8     flags: bit 0 HAS_THETA; bits 1–7 reserved, 0
5       8     f64    x (m, map frame), |x| ≤ 1e5
13      8     f64    y (m, map frame), |y| ≤ 1e5
21      8     f64    θ (rad; normalized; 0.0 and ignored without HAS_THETA), finite
======  ====  =====  ==========================================================

Diag message (JSON, UTF-8, no NaN/Infinity, ≤ :data:`DIAG_MAX_BYTES`)
----------------------------------------------------------------------

``{"v":1,"id":"r1","t":1712345678.25,"sigma":{"door":["r2","r1"]},"cycle_ms":{"p50":0.8,"p99":2.1},
"counters":{"overruns":0}}``: ``sigma`` maps each conflict zone the robot is in to its turn order
(robot ids, first goes first); ``cycle_ms`` holds named cycle-time statistics (ms, ≥ 0);
``counters`` named non-negative integer counters. Unknown top-level keys are ignored.

Version policy
--------------

Each payload carries a major and a minor version (diag: a major ``"v"`` only).

* A **major** version other than the receiver's is dropped (``bad-version``): a new major may change
  anything. Mixed-major fleets cannot talk; bump the major only when the layout must break.
* A **minor** version only extends: it may append fields after the last v1.0 field (state: after the
  id; goal: after θ) and give meaning to reserved flag bits. A receiver decodes the part it knows
  and ignores the rest when the minor is newer than its own; at its own (or an older) minor, extra
  bytes are ``trailing-bytes`` and set reserved bits are ``bad-flags``.
* Diag JSON gains keys without a version bump; receivers ignore keys they do not know.
"""

from __future__ import annotations

import json
import math
import numbers
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final

from agentd.comms.keys import MAX_ID_LEN, is_valid_id
from agentd.core.types import Footprint, Pose, RobotState, Twist

# ---------------------------------------------------------------------------------------------
# errors

ERROR_CODES: Final[frozenset[str]] = frozenset(
    {
        "truncated",  # fewer bytes than the layout needs
        "bad-magic",  # not a payload of this kind
        "bad-version",  # unknown major version
        "bad-id",  # id length or characters invalid
        "bad-flags",  # reserved flag bits set (at a known minor version)
        "not-finite",  # NaN or ±inf in a float field
        "out-of-range",  # a value outside its sane range
        "trailing-bytes",  # more bytes than the layout (at a known minor version)
        "bad-field",  # a field of the wrong type (diag JSON, or a bad value given to an encoder)
        "bad-json",  # diag: not UTF-8 JSON object
        "too-large",  # diag: over DIAG_MAX_BYTES
    }
)


class WireError(ValueError):
    """A payload that cannot be encoded or was rejected on decoding.

    ``code`` is one of :data:`ERROR_CODES` (stable, for counters); ``detail`` says what exactly.
    """

    def __init__(self, code: str, detail: str) -> None:
        assert code in ERROR_CODES, code
        super().__init__(f"{code}: {detail}")
        self.code = code
        self.detail = detail


# ---------------------------------------------------------------------------------------------
# common checks

MAX_ABS_XY: Final = 1e5  # m
MAX_SPEED_ON_WIRE: Final = 50.0  # m/s, hypot(vx, vy)
MAX_OMEGA_ON_WIRE: Final = 50.0  # rad/s
MAX_FOOTPRINT_DIM: Final = 10.0  # m
MAX_ROBOT_SPEED: Final = 20.0  # m/s, the gossiped max speed
MAX_STAMP: Final = 1e11  # s since the epoch (year ≈ 5100)

_TWO_PI: Final = 2.0 * math.pi


def wrap_angle(a: float) -> float:
    """Normalize a finite angle (rad) to (−π, π] (−π itself maps to π). Idempotent: an angle
    already in range is returned unchanged, so a decoded message re-encodes to the same bytes."""
    if -math.pi < a <= math.pi:
        return a
    r = math.atan2(math.sin(a), math.cos(a))
    return math.pi if r <= -math.pi else r


def _finite(name: str, v: float) -> None:
    if not math.isfinite(v):
        raise WireError("not-finite", f"{name} is {v!r}")


def _in_range(name: str, v: float, lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> None:
    ok = (lo < v if lo_open else lo <= v) and v <= hi
    if not ok:
        lb = "(" if lo_open else "["
        raise WireError("out-of-range", f"{name} = {v!r}{unit} is outside {lb}{lo:g}, {hi:g}]")


def _check_float_type(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise WireError("bad-field", f"{name} must be a number, got {type(v).__name__}")
    return float(v)


def _check_u64(name: str, v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise WireError("bad-field", f"{name} must be an int, got {type(v).__name__}")
    if not 0 <= v < 2**64:
        raise WireError("out-of-range", f"{name} = {v} does not fit in an unsigned 64-bit integer")
    return int(v)


def _check_id(rid: object) -> str:
    if not is_valid_id(rid):
        shown = repr(rid) if not isinstance(rid, str) or len(rid) <= 80 else repr(rid[:77] + "...")
        raise WireError("bad-id", f"robot id {shown} is not 1..{MAX_ID_LEN} characters of [A-Za-z0-9_-]")
    return rid  # type: ignore[return-value]


def _check_xy(x: float, y: float) -> None:
    _in_range("x", x, -MAX_ABS_XY, MAX_ABS_XY, unit=" m")
    _in_range("y", y, -MAX_ABS_XY, MAX_ABS_XY, unit=" m")


def _as_bytes(kind: str, payload: object) -> bytes:
    """bytes, bytearray, memoryview or anything with ``__bytes__`` (``zenoh.ZBytes``); never an int."""
    if isinstance(payload, bytes):
        return payload
    if isinstance(payload, bytearray | memoryview) or hasattr(type(payload), "__bytes__"):
        try:
            return bytes(payload)  # type: ignore[arg-type]
        except Exception as e:
            raise WireError("bad-field", f"{kind} payload could not be read as bytes: {e}"[:200]) from None
    raise WireError("bad-field", f"{kind} payload must be bytes, got {type(payload).__name__}")


def _check_version(kind: str, payload: bytes, magic: bytes, major: int) -> int:
    """Check magic and major version of a binary payload; returns its minor version."""
    n = len(payload)
    if payload[: min(n, 2)] != magic[: min(n, 2)]:
        raise WireError(
            "bad-magic", f"{kind} payload starts with {payload[:2].hex()}, expected {magic.hex()}"
        )
    if n < 4:
        raise WireError("truncated", f"{kind} payload of {n} B is shorter than its 4 B version header")
    if payload[2] != major:
        raise WireError(
            "bad-version", f"{kind} major version {payload[2]}.{payload[3]}, this receiver knows {major}.x"
        )
    return payload[3]


# ---------------------------------------------------------------------------------------------
# state

STATE_MAGIC: Final = b"aS"
STATE_MAJOR: Final = 1
STATE_MINOR: Final = 0
#: Layout of the fixed part (everything but the trailing id bytes).
STATE_STRUCT: Final = struct.Struct("<2sBBBBQQddddfffffff")
STATE_FIXED_SIZE: Final = STATE_STRUCT.size  # 82
STATE_MAX_SIZE: Final = STATE_FIXED_SIZE + MAX_ID_LEN  # 146
assert STATE_FIXED_SIZE == 82

FLAG_ARRIVED: Final = 0x01
FLAG_STALE: Final = 0x02
_STATE_KNOWN_FLAGS: Final = FLAG_ARRIVED | FLAG_STALE

#: Byte offset of every fixed field of the state layout (tests and tools patch payloads with these).
STATE_OFFSETS: Final[Mapping[str, int]] = {
    "magic": 0,
    "major": 2,
    "minor": 3,
    "flags": 4,
    "id_len": 5,
    "boot_nonce": 6,
    "seq": 14,
    "stamp": 22,
    "x": 30,
    "y": 38,
    "theta": 46,
    "vx": 54,
    "vy": 58,
    "omega": 62,
    "length": 66,
    "width": 70,
    "base_link_offset": 74,
    "max_speed": 78,
    "id": 82,
}
#: The float fields of the state layout and their struct formats ("d" f64, "f" f32).
STATE_FLOAT_FIELDS: Final[Mapping[str, str]] = {
    "stamp": "d",
    "x": "d",
    "y": "d",
    "theta": "d",
    "vx": "f",
    "vy": "f",
    "omega": "f",
    "length": "f",
    "width": "f",
    "base_link_offset": "f",
    "max_speed": "f",
}


def state_size(robot_id: str) -> int:
    """Exact size (bytes) of a v1.0 state payload for ``robot_id``: 82 + len(id)."""
    return STATE_FIXED_SIZE + len(robot_id.encode())


@dataclass(frozen=True, slots=True)
class StateMsg:
    """One gossiped state (see the module docstring for units and frames)."""

    robot_id: str
    boot_nonce: int
    seq: int
    stamp: float  # sender wall-clock time (s)
    x: float
    y: float
    theta: float
    vx: float
    vy: float
    omega: float
    length: float
    width: float
    base_link_offset: float
    max_speed: float
    arrived: bool = False
    stale: bool = False

    @property
    def pose(self) -> Pose:
        return Pose(self.x, self.y, self.theta)

    @property
    def twist(self) -> Twist:
        return Twist(self.vx, self.vy, self.omega)

    @property
    def footprint(self) -> Footprint:
        return Footprint(self.length, self.width, self.base_link_offset)

    @property
    def flags(self) -> int:
        return (FLAG_ARRIVED if self.arrived else 0) | (FLAG_STALE if self.stale else 0)

    def to_robot_state(self) -> RobotState:
        """The :class:`RobotState` a receiver observes (``stamp`` = sender time). A state the
        sender flagged STALE comes out stale with zero twist (a static obstacle)."""
        return RobotState(
            robot_id=self.robot_id,
            pose=self.pose,
            twist=Twist() if self.stale else self.twist,
            footprint=self.footprint,
            max_speed=self.max_speed,
            stamp=self.stamp,
            stale=self.stale,
        )

    @classmethod
    def from_robot_state(
        cls,
        state: RobotState,
        *,
        boot_nonce: int,
        seq: int,
        stamp: float | None = None,
        arrived: bool = False,
    ) -> StateMsg:
        """A message gossiping ``state`` (``stamp`` defaults to ``state.stamp``)."""
        p, t, f = state.pose, state.twist, state.footprint
        return cls(
            robot_id=state.robot_id,
            boot_nonce=boot_nonce,
            seq=seq,
            stamp=state.stamp if stamp is None else stamp,
            x=p.x,
            y=p.y,
            theta=p.theta,
            vx=t.vx,
            vy=t.vy,
            omega=t.omega,
            length=f.length,
            width=f.width,
            base_link_offset=f.base_link_offset,
            max_speed=state.max_speed,
            arrived=arrived,
            stale=state.stale,
        )


def _check_state_values(
    stamp: float,
    x: float,
    y: float,
    theta: float,
    vx: float,
    vy: float,
    omega: float,
    length: float,
    width: float,
    offset: float,
    max_speed: float,
) -> None:
    for name, v in (
        ("stamp", stamp),
        ("x", x),
        ("y", y),
        ("theta", theta),
        ("vx", vx),
        ("vy", vy),
        ("omega", omega),
        ("length", length),
        ("width", width),
        ("base_link_offset", offset),
        ("max_speed", max_speed),
    ):
        _finite(name, v)
    _in_range("stamp", stamp, 0.0, MAX_STAMP, unit=" s")
    _check_xy(x, y)
    speed = math.hypot(vx, vy)
    if speed > MAX_SPEED_ON_WIRE:
        raise WireError("out-of-range", f"speed hypot(vx, vy) = {speed:g} m/s exceeds {MAX_SPEED_ON_WIRE:g}")
    _in_range("omega", omega, -MAX_OMEGA_ON_WIRE, MAX_OMEGA_ON_WIRE, unit=" rad/s")
    _in_range("length", length, 0.0, MAX_FOOTPRINT_DIM, lo_open=True, unit=" m")
    _in_range("width", width, 0.0, MAX_FOOTPRINT_DIM, lo_open=True, unit=" m")
    _in_range("base_link_offset", offset, -MAX_FOOTPRINT_DIM, MAX_FOOTPRINT_DIM, unit=" m")
    _in_range("max_speed", max_speed, 0.0, MAX_ROBOT_SPEED, lo_open=True, unit=" m/s")


def encode_state(msg: StateMsg) -> bytes:
    """The v1.0 payload of ``msg`` (θ normalized). Raises :class:`WireError` for a message that
    receivers would drop, so a daemon never gossips garbage."""
    rid = _check_id(msg.robot_id)
    nonce = _check_u64("boot_nonce", msg.boot_nonce)
    seq = _check_u64("seq", msg.seq)
    vals = [
        _check_float_type(n, v)
        for n, v in (
            ("stamp", msg.stamp),
            ("x", msg.x),
            ("y", msg.y),
            ("theta", msg.theta),
            ("vx", msg.vx),
            ("vy", msg.vy),
            ("omega", msg.omega),
            ("length", msg.length),
            ("width", msg.width),
            ("base_link_offset", msg.base_link_offset),
            ("max_speed", msg.max_speed),
        )
    ]
    _check_state_values(*vals)
    vals[3] = wrap_angle(vals[3])
    rid_b = rid.encode()
    payload = (
        STATE_STRUCT.pack(STATE_MAGIC, STATE_MAJOR, STATE_MINOR, msg.flags, len(rid_b), nonce, seq, *vals)
        + rid_b
    )
    # f32 rounding can still push a tiny positive dimension to 0: check what receivers will see.
    decode_state(payload)
    return payload


def decode_state(payload: bytes | bytearray | memoryview) -> StateMsg:
    """Decode and validate a state payload; raises :class:`WireError` (only) if it is not valid."""
    b = _as_bytes("state", payload)
    minor = _check_version("state", b, STATE_MAGIC, STATE_MAJOR)
    n = len(b)
    if n < 6:
        raise WireError("truncated", f"state payload of {n} B is shorter than its 6 B header")
    id_len = b[5]
    if not 1 <= id_len <= MAX_ID_LEN:
        raise WireError("bad-id", f"robot id length {id_len} B, expected 1..{MAX_ID_LEN}")
    need = STATE_FIXED_SIZE + id_len
    if n < need:
        raise WireError("truncated", f"state payload of {n} B, the layout needs {need} B")
    if n > need and minor <= STATE_MINOR:
        raise WireError(
            "trailing-bytes", f"state payload of {n} B has {n - need} B after the {need} B layout"
        )
    (_, _, _, flags, _, nonce, seq, *vals) = STATE_STRUCT.unpack_from(b)
    if flags & ~_STATE_KNOWN_FLAGS and minor <= STATE_MINOR:
        raise WireError("bad-flags", f"reserved state flag bits set: 0x{flags:02x}")
    try:
        rid = b[STATE_FIXED_SIZE:need].decode("utf-8")
    except UnicodeDecodeError:
        raise WireError(
            "bad-id", f"robot id bytes {b[STATE_FIXED_SIZE:need][:80].hex()} are not UTF-8"
        ) from None
    _check_id(rid)
    _check_state_values(*vals)
    stamp, x, y, theta, vx, vy, omega, length, width, offset, max_speed = vals
    return StateMsg(
        robot_id=rid,
        boot_nonce=nonce,
        seq=seq,
        stamp=stamp,
        x=x,
        y=y,
        theta=wrap_angle(theta),
        vx=vx,
        vy=vy,
        omega=omega,
        length=length,
        width=width,
        base_link_offset=offset,
        max_speed=max_speed,
        arrived=bool(flags & FLAG_ARRIVED),
        stale=bool(flags & FLAG_STALE),
    )


# ---------------------------------------------------------------------------------------------
# goal

GOAL_MAGIC: Final = b"aG"
GOAL_MAJOR: Final = 1
GOAL_MINOR: Final = 0
GOAL_STRUCT: Final = struct.Struct("<2sBBBddd")
GOAL_SIZE: Final = GOAL_STRUCT.size  # 29
assert GOAL_SIZE == 29
GOAL_FLAG_HAS_THETA: Final = 0x01


@dataclass(frozen=True, slots=True)
class GoalMsg:
    """An operator's goal for one robot (the robot is named by the key): position, optional heading."""

    x: float
    y: float
    theta: float | None = None


def _check_goal_values(x: float, y: float, theta: float | None) -> None:
    _finite("x", x)
    _finite("y", y)
    if theta is not None:
        _finite("theta", theta)
    _check_xy(x, y)


def encode_goal(msg: GoalMsg) -> bytes:
    """The v1.0 payload of ``msg``; raises :class:`WireError` for values receivers would drop."""
    x = _check_float_type("x", msg.x)
    y = _check_float_type("y", msg.y)
    theta = None if msg.theta is None else _check_float_type("theta", msg.theta)
    _check_goal_values(x, y, theta)
    flags = 0 if theta is None else GOAL_FLAG_HAS_THETA
    return GOAL_STRUCT.pack(
        GOAL_MAGIC, GOAL_MAJOR, GOAL_MINOR, flags, x, y, 0.0 if theta is None else wrap_angle(theta)
    )


def decode_goal(payload: bytes | bytearray | memoryview) -> GoalMsg:
    """Decode and validate a goal payload; raises :class:`WireError` (only) if it is not valid."""
    b = _as_bytes("goal", payload)
    minor = _check_version("goal", b, GOAL_MAGIC, GOAL_MAJOR)
    n = len(b)
    if n < GOAL_SIZE:
        raise WireError("truncated", f"goal payload of {n} B, the layout needs {GOAL_SIZE} B")
    if n > GOAL_SIZE and minor <= GOAL_MINOR:
        raise WireError("trailing-bytes", f"goal payload of {n} B has {n - GOAL_SIZE} B after the layout")
    _, _, _, flags, x, y, theta = GOAL_STRUCT.unpack_from(b)
    if flags & ~GOAL_FLAG_HAS_THETA and minor <= GOAL_MINOR:
        raise WireError("bad-flags", f"reserved goal flag bits set: 0x{flags:02x}")
    has_theta = bool(flags & GOAL_FLAG_HAS_THETA)
    _finite("theta", theta)  # must be finite even when unused
    _check_goal_values(x, y, theta if has_theta else None)
    return GoalMsg(x, y, wrap_angle(theta) if has_theta else None)


# ---------------------------------------------------------------------------------------------
# diag

DIAG_VERSION: Final = 1
DIAG_MAX_BYTES: Final = 16 * 1024
_MAX_NAME_LEN: Final = 128  # zone, statistic and counter names


@dataclass(frozen=True)
class DiagMsg:
    """A robot's diagnostics for observers: σ (turn order of robot ids) per conflict zone, cycle-time
    statistics (ms) and counters. Mappings are copied into plain dicts; not hashable."""

    robot_id: str
    stamp: float  # sender wall-clock time (s)
    sigma: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    cycle_ms: Mapping[str, float] = field(default_factory=dict)
    counters: Mapping[str, int] = field(default_factory=dict)

    def to_json_obj(self) -> dict[str, Any]:
        return {
            "v": DIAG_VERSION,
            "id": self.robot_id,
            "t": self.stamp,
            "sigma": {z: list(order) for z, order in self.sigma.items()},
            "cycle_ms": dict(self.cycle_ms),
            "counters": dict(self.counters),
        }


def _check_name(what: str, name: object) -> str:
    if not isinstance(name, str) or not 1 <= len(name) <= _MAX_NAME_LEN:
        raise WireError(
            "bad-field", f"{what} name {name!r:.80} must be a string of 1..{_MAX_NAME_LEN} characters"
        )
    return name


def _check_mapping(what: str, m: object) -> Mapping[Any, Any]:
    if not isinstance(m, Mapping):
        raise WireError("bad-field", f"{what} must be an object, got {type(m).__name__}")
    return m


def _validated_diag(rid: object, stamp: object, sigma: object, cycle_ms: object, counters: object) -> DiagMsg:
    rid = _check_id(rid)
    t = _check_float_type("t", stamp)
    _finite("t", t)
    _in_range("t", t, 0.0, MAX_STAMP, unit=" s")
    sig: dict[str, tuple[str, ...]] = {}
    for z, order in _check_mapping("sigma", sigma).items():
        _check_name("zone", z)
        if not isinstance(order, list | tuple):
            raise WireError(
                "bad-field", f"sigma[{z!r}] must be a list of robot ids, got {type(order).__name__}"
            )
        sig[z] = tuple(_check_id(r) for r in order)
    cyc: dict[str, float] = {}
    for k, v in _check_mapping("cycle_ms", cycle_ms).items():
        _check_name("cycle_ms", k)
        fv = _check_float_type(f"cycle_ms[{k!r}]", v)
        _finite(f"cycle_ms[{k!r}]", fv)
        _in_range(f"cycle_ms[{k!r}]", fv, 0.0, 1e9, unit=" ms")
        cyc[k] = fv
    cnt: dict[str, int] = {}
    for k, v in _check_mapping("counters", counters).items():
        _check_name("counter", k)
        if isinstance(v, bool) or not isinstance(v, int):
            raise WireError("bad-field", f"counters[{k!r}] must be an integer, got {type(v).__name__}")
        if not 0 <= v < 2**63:
            raise WireError("out-of-range", f"counters[{k!r}] = {v} is negative or too large")
        cnt[k] = v
    return DiagMsg(rid, t, sig, cyc, cnt)


def encode_diag(msg: DiagMsg) -> bytes:
    """Compact JSON (UTF-8) of ``msg``; raises :class:`WireError` if invalid or over the size cap."""
    m = _validated_diag(msg.robot_id, msg.stamp, msg.sigma, msg.cycle_ms, msg.counters)
    b = json.dumps(m.to_json_obj(), separators=(",", ":"), allow_nan=False).encode()
    if len(b) > DIAG_MAX_BYTES:
        raise WireError("too-large", f"diag of {len(b)} B exceeds {DIAG_MAX_BYTES} B")
    return b


def _reject_constant(name: str) -> float:
    raise WireError("not-finite", f"diag JSON contains {name}")


def decode_diag(payload: bytes | bytearray | memoryview) -> DiagMsg:
    """Decode and validate a diag payload; raises :class:`WireError` (only) if it is not valid."""
    b = _as_bytes("diag", payload)
    if len(b) > DIAG_MAX_BYTES:
        raise WireError("too-large", f"diag payload of {len(b)} B exceeds {DIAG_MAX_BYTES} B")
    try:
        obj = json.loads(b.decode("utf-8"), parse_constant=_reject_constant)
    except WireError:
        raise
    except Exception as e:  # UnicodeDecodeError, JSONDecodeError, RecursionError on deep nesting, ...
        raise WireError(
            "bad-json", f"diag payload is not UTF-8 JSON: {type(e).__name__}: {e}"[:200]
        ) from None
    if not isinstance(obj, dict):
        raise WireError("bad-json", f"diag payload must be a JSON object, got {type(obj).__name__}")
    v = obj.get("v")
    if isinstance(v, bool) or not isinstance(v, int):
        raise WireError("bad-version", f"diag version {v!r:.40} is not an integer")
    if v != DIAG_VERSION:
        raise WireError("bad-version", f"diag version {v}, this receiver knows {DIAG_VERSION}")
    for k in ("id", "t"):
        if k not in obj:
            raise WireError("bad-field", f"diag lacks {k!r}")
    return _validated_diag(
        obj["id"], obj["t"], obj.get("sigma", {}), obj.get("cycle_ms", {}), obj.get("counters", {})
    )
