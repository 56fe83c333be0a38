"""Wire format and key expressions (agentd.comms.wire, agentd.comms.keys).

The state layout is checked against the documented byte offsets; every error code is triggered by
patching a valid payload at those offsets; decoders are fuzzed with random and mutated bytes and
must never raise anything but WireError.
"""

from __future__ import annotations

import dataclasses
import json
import math
import struct

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from agentd.comms import keys
from agentd.comms.wire import (
    DIAG_MAX_BYTES,
    ERROR_CODES,
    GOAL_SIZE,
    STATE_FIXED_SIZE,
    STATE_FLOAT_FIELDS,
    STATE_MAX_SIZE,
    STATE_OFFSETS,
    DiagMsg,
    GoalMsg,
    StateMsg,
    WireError,
    decode_diag,
    decode_goal,
    decode_state,
    encode_diag,
    encode_goal,
    encode_state,
    state_size,
    wrap_angle,
)
from agentd.core.types import Footprint, Pose, RobotState, Twist


def make_state(**kw) -> StateMsg:
    base = dict(
        robot_id="r1",
        boot_nonce=0x1234_5678_9ABC_DEF0,
        seq=7,
        stamp=1_712_345_678.25,
        x=1.5,
        y=-2.25,
        theta=0.5,
        vx=1.25,
        vy=-0.5,
        omega=0.75,
        length=0.5,
        width=0.4375,
        base_link_offset=0.125,
        max_speed=2.0,
        arrived=False,
        stale=False,
    )
    base.update(kw)
    return StateMsg(**base)


VALID = encode_state(make_state())


def patched(payload: bytes, field: str, value, fmt: str | None = None) -> bytes:
    b = bytearray(payload)
    fmt = (
        fmt
        or {"major": "B", "minor": "B", "flags": "B", "id_len": "B"}.get(field)
        or STATE_FLOAT_FIELDS[field]
    )
    struct.pack_into("<" + fmt, b, STATE_OFFSETS[field], value)
    return bytes(b)


def code_of(fn, payload) -> str:
    with pytest.raises(WireError) as ei:
        fn(payload)
    assert ei.value.code in ERROR_CODES
    return ei.value.code


# ---------------------------------------------------------------------------------------------- keys


def test_keys_build_and_parse():
    assert keys.state_key("lab", "r-1_a") == "agentd/lab/r-1_a/state"
    assert keys.alive_key("lab", "r1") == "agentd/lab/r1/alive"
    assert keys.diag_key("lab", "r1") == "agentd/lab/r1/diag"
    assert keys.goal_key("lab", "r1") == "agentd/lab/r1/goal"
    assert keys.state_wildcard("lab") == "agentd/lab/*/state"
    assert keys.alive_wildcard("lab") == "agentd/lab/*/alive"
    assert keys.diag_wildcard("lab") == "agentd/lab/*/diag"
    assert keys.fleet_wildcard("lab") == "agentd/lab/**"
    assert keys.parse_key("agentd/lab/r1/state") == ("lab", "r1", "state")
    p = keys.parse_key("agentd/lab/r1/goal", fleet="lab", kind="goal")
    assert (p.fleet, p.robot_id, p.kind) == ("lab", "r1", "goal")


@pytest.mark.parametrize(
    "bad",
    [
        "",
        "x" * 65,
        "r 1",
        "r/1",
        "r*",
        "r.1",
        "r#1",
        "r?",
        "rö",
        None,
        7,
    ],
)
def test_validate_id_rejects(bad):
    with pytest.raises(ValueError, match="robot id"):
        keys.validate_id(bad)


def test_validate_id_accepts_limits():
    assert keys.validate_id("a") == "a"
    assert keys.validate_id("A-z_09" + "x" * 58) == "A-z_09" + "x" * 58
    with pytest.raises(ValueError, match="fleet name"):
        keys.state_key("bad fleet", "r1")
    with pytest.raises(ValueError, match="kind"):
        keys.key("lab", "r1", "cmd_vel")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "key",
    [
        "agentd/lab/r1",
        "agentd/lab/r1/state/extra",
        "other/lab/r1/state",
        "agentd/lab/*/state",
        "agentd/lab//state",
        "agentd/lab/r1/cmd_vel",
        "agentd/la b/r1/state",
        "",
    ],
)
def test_parse_key_rejects_foreign(key):
    with pytest.raises(keys.ForeignKeyError):
        keys.parse_key(key)


def test_parse_key_fleet_and_kind_filters():
    with pytest.raises(keys.ForeignKeyError, match="fleet"):
        keys.parse_key("agentd/other/r1/state", fleet="lab")
    with pytest.raises(keys.ForeignKeyError, match="'diag' key"):
        keys.parse_key("agentd/lab/r1/diag", kind="state")


# ---------------------------------------------------------------------------------------------- state

ids = st.from_regex(r"[A-Za-z0-9_-]{1,64}", fullmatch=True)
states = st.builds(
    StateMsg,
    robot_id=ids,
    boot_nonce=st.integers(0, 2**64 - 1),
    seq=st.integers(0, 2**64 - 1),
    stamp=st.floats(0.0, 1e11),
    x=st.floats(-1e5, 1e5),
    y=st.floats(-1e5, 1e5),
    theta=st.floats(allow_nan=False, allow_infinity=False),
    vx=st.floats(-35.0, 35.0),
    vy=st.floats(-35.0, 35.0),
    omega=st.floats(-50.0, 50.0),
    length=st.floats(1e-3, 10.0),
    width=st.floats(1e-3, 10.0),
    base_link_offset=st.floats(-10.0, 10.0),
    max_speed=st.floats(1e-3, 20.0),
    arrived=st.booleans(),
    stale=st.booleans(),
)


def f32(v: float) -> float:
    return float(np.float32(v))


@settings(max_examples=300, deadline=None)
@given(states)
@example(make_state(theta=3.9542827761038576e263))  # wrapped θ must re-encode to the same bytes
@example(make_state(theta=-math.pi))
def test_state_round_trip(msg):
    b = encode_state(msg)
    assert len(b) == state_size(msg.robot_id) == STATE_FIXED_SIZE + len(msg.robot_id)
    d = decode_state(b)
    assert (d.robot_id, d.boot_nonce, d.seq, d.arrived, d.stale) == (
        msg.robot_id,
        msg.boot_nonce,
        msg.seq,
        msg.arrived,
        msg.stale,
    )
    assert (d.stamp, d.x, d.y) == (msg.stamp, msg.x, msg.y)  # f64: exact
    assert -math.pi < d.theta <= math.pi
    assert math.isclose(math.cos(d.theta), math.cos(msg.theta), abs_tol=1e-9)
    assert math.isclose(math.sin(d.theta), math.sin(msg.theta), abs_tol=1e-9)
    for name in ("vx", "vy", "omega", "length", "width", "base_link_offset", "max_speed"):
        assert getattr(d, name) == f32(getattr(msg, name)), name  # f32: exactly the f32 rounding
        assert math.isclose(getattr(d, name), getattr(msg, name), rel_tol=1e-7, abs_tol=1e-37), name
    assert encode_state(d) == b  # a decoded message re-encodes to the same bytes


def test_payload_size_constants():
    assert STATE_FIXED_SIZE == 82
    assert len(VALID) == 84 == state_size("r1")
    assert len(encode_state(make_state(robot_id="x" * 64))) == STATE_MAX_SIZE == 146
    assert len(encode_state(make_state(robot_id="a"))) == 83
    assert GOAL_SIZE == 29
    assert len(encode_goal(GoalMsg(1.0, 2.0))) == GOAL_SIZE


def test_layout_matches_documented_offsets():
    m = make_state(theta=0.5, arrived=True)
    b = encode_state(m)
    assert b[0:2] == b"aS"
    assert (b[STATE_OFFSETS["major"]], b[STATE_OFFSETS["minor"]]) == (1, 0)
    assert b[STATE_OFFSETS["flags"]] == 0x01
    assert b[STATE_OFFSETS["id_len"]] == 2
    assert struct.unpack_from("<Q", b, STATE_OFFSETS["boot_nonce"])[0] == m.boot_nonce
    assert struct.unpack_from("<Q", b, STATE_OFFSETS["seq"])[0] == m.seq
    for name, fmt in STATE_FLOAT_FIELDS.items():
        assert struct.unpack_from("<" + fmt, b, STATE_OFFSETS[name])[0] == getattr(m, name), name
    assert b[STATE_OFFSETS["id"] :] == b"r1"
    # the offsets tile the fixed part without gaps
    sizes = {"magic": 2, "major": 1, "minor": 1, "flags": 1, "id_len": 1, "boot_nonce": 8, "seq": 8}
    sizes |= {k: struct.calcsize(f) for k, f in STATE_FLOAT_FIELDS.items()}
    ordered = sorted((o, k) for k, o in STATE_OFFSETS.items() if k != "id")
    for (o, k), (o2, _) in zip(ordered, [*ordered[1:], (STATE_OFFSETS["id"], "id")], strict=True):
        assert o + sizes[k] == o2, k
    assert encode_state(make_state(stale=True))[STATE_OFFSETS["flags"]] == 0x02


def test_theta_normalized():
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(math.pi) == math.pi
    for th in (3 * math.pi, -3 * math.pi, 1e6, -7.0, 0.0):
        d = decode_state(encode_state(make_state(theta=th)))
        assert -math.pi < d.theta <= math.pi
        assert math.isclose(math.cos(d.theta), math.cos(th), abs_tol=1e-9)
    # a sender that does not normalize is normalized on receive
    d = decode_state(patched(VALID, "theta", 4.0))
    assert math.isclose(d.theta, 4.0 - 2 * math.pi)


def test_truncated_at_every_length():
    for b in (VALID, encode_state(make_state(robot_id="x" * 64))):
        for n in range(len(b)):
            assert code_of(decode_state, b[:n]) == "truncated", n


def test_bad_magic():
    for i in (0, 1):
        b = bytearray(VALID)
        b[i] ^= 0xFF
        assert code_of(decode_state, bytes(b)) == "bad-magic"
    assert code_of(decode_state, b"{") == "bad-magic"
    assert code_of(decode_state, encode_goal(GoalMsg(1.0, 2.0))) == "bad-magic"
    assert code_of(decode_goal, VALID) == "bad-magic"


def test_bad_version_and_minor_policy():
    assert code_of(decode_state, patched(VALID, "major", 2)) == "bad-version"
    assert code_of(decode_state, patched(VALID, "major", 0)) == "bad-version"
    assert code_of(decode_state, patched(VALID, "major", 2)[:4]) == "bad-version"
    # same minor: extra bytes and reserved flags are errors
    assert code_of(decode_state, VALID + b"\x00") == "trailing-bytes"
    assert code_of(decode_state, patched(VALID, "flags", 0x80)) == "bad-flags"
    # newer minor: appended fields and new flag bits are ignored
    newer = patched(patched(VALID, "minor", 1), "flags", 0x81) + b"future fields"
    d = decode_state(newer)
    assert d == dataclasses.replace(decode_state(VALID), arrived=True)
    # but a newer minor still needs the whole v1.0 layout
    assert code_of(decode_state, patched(VALID, "minor", 1)[:-1]) == "truncated"


def test_bad_id():
    assert code_of(decode_state, patched(VALID, "id_len", 0)) == "bad-id"
    assert code_of(decode_state, patched(VALID, "id_len", 65)) == "bad-id"
    assert code_of(decode_state, VALID[:-2] + b"r ") == "bad-id"
    assert code_of(decode_state, VALID[:-2] + b"\xff\xfe") == "bad-id"  # not UTF-8
    assert code_of(decode_state, VALID[:-2] + "é".encode()) == "bad-id"  # UTF-8, not allowed
    for bad in ("", "r 1", "x" * 65):
        assert code_of(encode_state, make_state(robot_id=bad)) == "bad-id"


@pytest.mark.parametrize("field", list(STATE_FLOAT_FIELDS))
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_not_finite_in_every_float_field(field, value):
    assert code_of(decode_state, patched(VALID, field, value)) == "not-finite"
    assert code_of(encode_state, make_state(**{field: value})) == "not-finite"


@pytest.mark.parametrize(
    "field,value",
    [
        ("x", 1e5 + 1.0),
        ("x", -1e300),
        ("y", -2e5),
        ("stamp", -1.0),
        ("stamp", 1e12),
        ("vx", 60.0),
        ("vy", -50.5),
        ("omega", 51.0),
        ("omega", -1e30),
        ("length", 0.0),
        ("length", 10.5),
        ("width", -0.1),
        ("width", 1e30),
        ("base_link_offset", 10.5),
        ("max_speed", 0.0),
        ("max_speed", 21.0),
        ("max_speed", -1.0),
    ],
)
def test_out_of_range(field, value):
    assert code_of(decode_state, patched(VALID, field, value)) == "out-of-range"
    assert code_of(encode_state, make_state(**{field: value})) == "out-of-range"


def test_speed_limit_is_on_the_vector():
    assert code_of(encode_state, make_state(vx=40.0, vy=40.0)) == "out-of-range"
    decode_state(encode_state(make_state(vx=35.0, vy=35.0)))


def test_encoder_rejects_bad_fields():
    assert code_of(encode_state, make_state(seq=-1)) == "out-of-range"
    assert code_of(encode_state, make_state(boot_nonce=2**64)) == "out-of-range"
    assert code_of(encode_state, make_state(seq=1.5)) == "bad-field"
    assert code_of(encode_state, make_state(x="1.0")) == "bad-field"
    assert code_of(encode_state, make_state(length=1e-46)) == "out-of-range"  # f32 rounds it to 0
    # numpy scalars are fine
    encode_state(make_state(x=np.float64(1.0), vx=np.float32(0.5), seq=np.int64(3)))


def test_non_bytes_payload():
    assert code_of(decode_state, None) == "bad-field"
    assert code_of(decode_state, 12) == "bad-field"  # bytes(12) would be 12 zero bytes: refuse ints
    assert decode_state(memoryview(VALID)) == decode_state(bytearray(VALID))


def test_to_and_from_robot_state():
    m = make_state()
    rs = m.to_robot_state()
    assert rs == RobotState(
        "r1",
        Pose(1.5, -2.25, 0.5),
        Twist(1.25, -0.5, 0.75),
        Footprint(0.5, 0.4375, 0.125),
        2.0,
        stamp=m.stamp,
        stale=False,
    )
    assert StateMsg.from_robot_state(rs, boot_nonce=m.boot_nonce, seq=m.seq) == m
    assert StateMsg.from_robot_state(rs, boot_nonce=1, seq=2, stamp=5.0, arrived=True).stamp == 5.0
    s = make_state(stale=True).to_robot_state()
    assert s.stale and s.twist == Twist() and s.pose == Pose(1.5, -2.25, 0.5)


# ---------------------------------------------------------------------------------------------- fuzz


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=200))
def test_fuzz_random_bytes_only_wire_error(b):
    for dec in (decode_state, decode_goal, decode_diag):
        try:
            dec(b)
        except WireError as e:
            assert e.code in ERROR_CODES


@settings(max_examples=500, deadline=None)
@given(
    st.sampled_from([VALID, encode_state(make_state(robot_id="x" * 64))]),
    st.lists(st.tuples(st.integers(0, STATE_MAX_SIZE), st.integers(0, 255)), min_size=1, max_size=6),
    st.integers(-5, 5),
)
def test_fuzz_mutated_state_only_wire_error(base, flips, cut):
    b = bytearray(base)
    for i, v in flips:
        if i < len(b):
            b[i] = v
    b = bytes(b[: len(b) + cut]) if cut < 0 else bytes(b) + bytes(cut)
    try:
        d = decode_state(b)
    except WireError as e:
        assert e.code in ERROR_CODES
    else:
        assert encode_state(d)  # whatever decodes is valid enough to re-send


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=10),
    lambda ch: st.lists(ch, max_size=4) | st.dictionaries(st.text(max_size=8), ch, max_size=4),
    max_leaves=12,
)


@settings(max_examples=300, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(["v", "id", "t", "sigma", "cycle_ms", "counters", "x"]), json_values, max_size=7
    )
)
def test_fuzz_diag_json_only_wire_error(obj):
    try:
        b = json.dumps(obj).encode()  # NaN/Infinity literals included
    except ValueError:
        return
    try:
        decode_diag(b)
    except WireError as e:
        assert e.code in ERROR_CODES


# ---------------------------------------------------------------------------------------------- goal


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-1e5, 1e5), st.floats(-1e5, 1e5), st.none() | st.floats(allow_nan=False, allow_infinity=False)
)
def test_goal_round_trip(x, y, theta):
    b = encode_goal(GoalMsg(x, y, theta))
    assert len(b) == GOAL_SIZE
    g = decode_goal(b)
    assert (g.x, g.y) == (x, y)
    if theta is None:
        assert g.theta is None
    else:
        assert -math.pi < g.theta <= math.pi
        assert math.isclose(math.cos(g.theta), math.cos(theta), abs_tol=1e-9)
        assert math.isclose(math.sin(g.theta), math.sin(theta), abs_tol=1e-9)


def test_goal_errors():
    b = encode_goal(GoalMsg(1.0, 2.0, 0.5))
    for n in range(len(b)):
        assert code_of(decode_goal, b[:n]) == "truncated", n
    assert code_of(decode_goal, b + b"\x00") == "trailing-bytes"
    assert code_of(decode_goal, b[:2] + b"\x02" + b[3:]) == "bad-version"
    assert code_of(decode_goal, b[:4] + b"\x02" + b[5:]) == "bad-flags"
    for off in (5, 13, 21):
        for v in (math.nan, math.inf):
            bb = bytearray(b)
            struct.pack_into("<d", bb, off, v)
            assert code_of(decode_goal, bytes(bb)) == "not-finite", off
    bb = bytearray(b)
    struct.pack_into("<d", bb, 5, 2e5)
    assert code_of(decode_goal, bytes(bb)) == "out-of-range"
    assert code_of(encode_goal, GoalMsg(math.nan, 0.0)) == "not-finite"
    assert code_of(encode_goal, GoalMsg(0.0, 1e6)) == "out-of-range"
    assert code_of(encode_goal, GoalMsg(0.0, 0.0, math.inf)) == "not-finite"
    # a newer minor may append fields
    assert decode_goal(b[:3] + b"\x01" + b[4:] + b"xyz") == decode_goal(b)


# ---------------------------------------------------------------------------------------------- diag


def test_diag_round_trip_and_compact():
    m = DiagMsg(
        "r1",
        1_712_345_678.5,
        sigma={"door": ("r2", "r1")},
        cycle_ms={"p50": 0.8, "p99": 2.5},
        counters={"overruns": 3, "seq-regression": 1},
    )
    b = encode_diag(m)
    assert b" " not in b
    assert decode_diag(b) == m
    assert json.loads(b)["v"] == 1
    # unknown keys are ignored, missing optional sections default to empty
    extra = json.dumps({"v": 1, "id": "r1", "t": 2.0, "future": [1, 2]}).encode()
    assert decode_diag(extra) == DiagMsg("r1", 2.0)


def test_diag_errors():
    def enc(obj) -> bytes:
        return json.dumps(obj).encode()

    ok = {"v": 1, "id": "r1", "t": 1.0}
    assert code_of(decode_diag, enc({**ok, "v": 2})) == "bad-version"
    assert code_of(decode_diag, enc({**ok, "v": "1"})) == "bad-version"
    assert code_of(decode_diag, enc({"id": "r1", "t": 1.0})) == "bad-version"
    assert code_of(decode_diag, b"\xff{") == "bad-json"
    assert code_of(decode_diag, b"[1, 2]") == "bad-json"
    assert code_of(decode_diag, b"{") == "bad-json"
    assert code_of(decode_diag, b"[" * 10_000) == "bad-json"
    assert code_of(decode_diag, b'{"v":1,"id":"r1","t":NaN}') == "not-finite"
    assert code_of(decode_diag, b'{"v":1,"id":"r1","t":1e999}') == "not-finite"
    assert code_of(decode_diag, enc({**ok, "cycle_ms": {"p50": -1}})) == "out-of-range"
    assert code_of(decode_diag, enc({**ok, "counters": {"n": -1}})) == "out-of-range"
    assert code_of(decode_diag, enc({**ok, "counters": {"n": 1.5}})) == "bad-field"
    assert code_of(decode_diag, enc({**ok, "sigma": {"door": "r1"}})) == "bad-field"
    assert code_of(decode_diag, enc({**ok, "sigma": {"door": ["r 1"]}})) == "bad-id"
    assert code_of(decode_diag, enc({**ok, "sigma": []})) == "bad-field"
    assert code_of(decode_diag, enc({**ok, "id": "a/b"})) == "bad-id"
    assert code_of(decode_diag, enc({"v": 1, "id": "r1"})) == "bad-field"
    assert code_of(decode_diag, b" " * (DIAG_MAX_BYTES + 1)) == "too-large"
    big = DiagMsg("r1", 1.0, counters={f"c{i:05d}": i for i in range(2000)})
    assert code_of(encode_diag, big) == "too-large"
    assert code_of(encode_diag, DiagMsg("r1", 1.0, cycle_ms={"p50": math.nan})) == "not-finite"
