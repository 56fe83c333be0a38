"""The neighbour table (agentd.comms.neighbours): validation, sequence and restart rules, staleness,
forgetting and liveliness on an injected clock, drop counters and once-only problem reports."""

from __future__ import annotations

import struct
import threading

import pytest

from agentd.comms.keys import state_key
from agentd.comms.neighbours import DROP_REASONS, NeighbourTable
from agentd.comms.wire import ERROR_CODES, STATE_OFFSETS, StateMsg, encode_state
from agentd.core.types import Pose, Twist

FLEET = "lab"


class Clock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def msg(rid: str = "r2", seq: int = 1, nonce: int = 11, stamp: float = 1000.0, **kw) -> StateMsg:
    base = dict(
        robot_id=rid,
        boot_nonce=nonce,
        seq=seq,
        stamp=stamp,
        x=1.0,
        y=2.0,
        theta=0.25,
        vx=1.0,
        vy=0.0,
        omega=0.5,
        length=0.5,
        width=0.25,
        base_link_offset=0.0,
        max_speed=2.0,
    )
    base.update(kw)
    return StateMsg(**base)


def feed(table: NeighbourTable, m: StateMsg, key_id: str | None = None):
    return table.receive(state_key(FLEET, key_id or m.robot_id), encode_state(m))


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def table(clock) -> NeighbourTable:
    return NeighbourTable("r1", FLEET, stale_after=0.5, forget_after=10.0, clock=clock)


def only_drop(table: NeighbourTable) -> dict[str, int]:
    return {k: v for k, v in table.counters().items() if v}


def test_accepts_and_snapshots_as_received(table, clock):
    m = msg(x=3.0, vx=1.5)
    assert feed(table, m) == m
    (s,) = table.snapshot()
    assert s == m.to_robot_state()
    assert not s.stale and s.twist == Twist(1.5, 0.0, 0.5) and s.stamp == 1000.0
    assert only_drop(table) == {}
    assert table.stats()["accepted"] == 1
    assert table.latest("r2") == m
    assert table.drain_new_problems() == []


def test_counters_cover_every_reason(table):
    assert set(table.counters()) == set(DROP_REASONS) >= ERROR_CODES
    assert all(v == 0 for v in table.counters().values())


def test_latest_per_robot_sorted(table):
    feed(table, msg("r3", seq=1, x=5.0))
    feed(table, msg("r2", seq=1, x=1.0))
    feed(table, msg("r2", seq=2, x=1.5))
    snap = table.snapshot()
    assert [s.robot_id for s in snap] == ["r2", "r3"]
    assert snap[0].pose.x == 1.5


def test_sequence_regression_and_duplicate_dropped_and_counted(table):
    assert feed(table, msg(seq=5, x=1.0))
    assert feed(table, msg(seq=4, x=9.0)) is None
    assert feed(table, msg(seq=2, x=9.0)) is None
    assert feed(table, msg(seq=5, x=9.0)) is None
    assert only_drop(table) == {"seq-regression": 2, "duplicate": 1}
    assert table.snapshot()[0].pose.x == 1.0  # still the seq-5 state
    assert feed(table, msg(seq=6, x=2.0))
    assert table.snapshot()[0].pose.x == 2.0


def test_arrived_lists_every_accepted_state_once_in_order(table):
    """Two states of r2 between two reads: the snapshot has the newer, ``drain_arrived`` both (for
    the common stamp), and dropped ones are not among them."""
    feed(table, msg("r2", seq=1, x=1.0, stamp=1000.0))
    feed(table, msg("r3", seq=1, x=5.0, stamp=1000.01))
    feed(table, msg("r2", seq=2, x=1.5, stamp=1000.025))
    feed(table, msg("r2", seq=2, x=9.0, stamp=1000.05))  # duplicate sequence: dropped
    assert table.snapshot()[0].pose.x == 1.5
    got = table.drain_arrived()
    assert [(s.robot_id, s.pose.x, s.stamp) for s in got] == [
        ("r2", 1.0, 1000.0), ("r3", 5.0, 1000.01), ("r2", 1.5, 1000.025)
    ]
    assert table.drain_arrived() == ()  # drained
    feed(table, msg("r2", seq=3, x=2.0, stamp=1000.05))
    assert [s.pose.x for s in table.drain_arrived()] == [2.0]


def test_restart_with_new_boot_nonce_accepted(table, clock):
    assert feed(table, msg(seq=1000, nonce=11, stamp=1000.0, x=1.0))
    clock.t += 0.05
    # a restarted daemon starts its sequence over, with a new nonce and a newer sender time
    assert feed(table, msg(seq=0, nonce=22, stamp=1000.2, x=4.0))
    assert table.snapshot()[0].pose.x == 4.0
    assert feed(table, msg(seq=1, nonce=22, stamp=1000.3, x=5.0))
    # late messages of the old boot are dropped, even with a newer sender time
    assert feed(table, msg(seq=1001, nonce=11, stamp=1000.9, x=9.0)) is None
    assert only_drop(table) == {"old-boot": 1}
    assert table.stats()["restarts"] == 1
    assert table.snapshot()[0].pose.x == 5.0


def test_new_nonce_with_older_time_refused_while_live_accepted_when_quiet(table, clock):
    assert feed(table, msg(seq=5, nonce=11, stamp=1000.0))
    clock.t += 0.1
    assert feed(table, msg(seq=0, nonce=33, stamp=999.0, x=7.0)) is None
    assert only_drop(table) == {"boot-not-newer": 1}
    clock.t += 0.5  # the live boot has gone quiet: a restart whose clock stepped back gets in
    assert feed(table, msg(seq=0, nonce=33, stamp=999.0, x=7.0))
    assert table.snapshot()[0].pose.x == 7.0


def test_staleness_and_forgetting_on_the_receiver_clock(table, clock):
    t0 = clock.t
    feed(table, msg(x=3.0, y=4.0, theta=1.0, vx=1.0, omega=0.5, stamp=5e9))  # sender clock far ahead
    assert not table.snapshot(t0 + 0.5)[0].stale  # heard within stale_after
    (s,) = table.snapshot(t0 + 0.51)
    assert s.stale and s.twist == Twist() and s.pose == Pose(3.0, 4.0, 1.0)
    assert s.footprint.length == 0.5 and s.max_speed == 2.0 and s.stamp == 5e9
    assert len(table.snapshot(t0 + 10.0)) == 1  # not yet forgotten
    assert table.snapshot(t0 + 10.01) == ()
    assert len(table) == 0 and table.latest("r2") is None
    assert table.stats()["forgotten"] == 1
    # default clock argument: snapshot() reads the injected clock
    clock.t = t0 + 20.0
    feed(table, msg(seq=2))
    assert not table.snapshot()[0].stale
    clock.t += 0.6
    assert table.snapshot()[0].stale


def test_stale_robot_fresh_again_when_heard(table, clock):
    feed(table, msg(seq=1))
    clock.t += 1.0
    assert table.snapshot()[0].stale
    feed(table, msg(seq=2))
    assert not table.snapshot()[0].stale


def test_liveliness_loss_makes_stale_immediately(table, clock):
    feed(table, msg(vx=1.0))
    table.set_alive("r2", True)
    assert not table.snapshot()[0].stale
    table.set_alive("r2", False)
    (s,) = table.snapshot()  # same instant: no time has passed
    assert s.stale and s.twist == Twist()
    feed(table, msg(seq=2, x=1.5))  # messages still arriving: stale, at the newest pose
    (s,) = table.snapshot()
    assert s.stale and s.pose.x == 1.5
    table.set_alive("r2", True)
    assert not table.snapshot()[0].stale


def test_liveliness_by_key_and_restart_clears_lost_token(table, clock):
    feed(table, msg(seq=9, nonce=1))
    assert table.on_liveliness("agentd/lab/r2/alive", False)
    assert not table.on_liveliness("agentd/other/r2/alive", True)  # foreign fleet ignored
    assert not table.on_liveliness("agentd/lab/r2/state", True)  # not a token key
    assert table.snapshot()[0].stale
    clock.t += 0.01
    feed(table, msg(seq=0, nonce=2, stamp=1001.0))  # the daemon restarted
    assert not table.snapshot()[0].stale


def test_liveliness_before_state_and_forget(table, clock):
    table.set_alive("r2", False)
    feed(table, msg())
    assert table.snapshot()[0].stale
    clock.t += 11.0
    assert table.snapshot() == ()
    feed(table, msg(seq=2))  # forgotten along with its lost token: a fresh start
    assert not table.snapshot()[0].stale


def test_sender_flagged_stale(table):
    feed(table, msg(stale=True, vx=1.0))
    (s,) = table.snapshot()
    assert s.stale and s.twist == Twist()


def test_id_mismatch_own_id_and_foreign_keys(table):
    assert feed(table, msg("r3"), key_id="r2") is None
    assert feed(table, msg("r1")) is None  # our own id
    p = encode_state(msg())
    assert table.receive("agentd/other/r2/state", p) is None
    assert table.receive("agentd/lab/r2/diag", p) is None
    assert table.receive("agentd/lab/r.2/state", p) is None
    assert table.receive("garbage", p) is None
    assert only_drop(table) == {"id-mismatch": 1, "own-id": 1, "bad-key": 4}
    assert table.snapshot() == ()


def test_every_decode_error_counted_never_raised(table):
    good = encode_state(msg())
    nan = bytearray(good)
    struct.pack_into("<d", nan, STATE_OFFSETS["x"], float("nan"))
    big = bytearray(good)
    struct.pack_into("<d", big, STATE_OFFSETS["y"], 1e9)
    bad = [b"", good[:10], b"\x00" * 84, good[:2] + b"\x09" + good[3:], bytes(nan), bytes(big), good + b"x"]
    for b in bad:
        assert table.receive(state_key(FLEET, "r2"), b) is None
    assert only_drop(table) == {
        "truncated": 2,
        "bad-magic": 1,
        "bad-version": 1,
        "not-finite": 1,
        "out-of-range": 1,
        "trailing-bytes": 1,
    }
    assert len(table.drain_new_problems()) == 6


def test_problems_reported_once_per_reason_and_robot(table):
    for _ in range(100):
        table.receive(state_key(FLEET, "r2"), b"garbage!")
    probs = table.drain_new_problems()
    assert len(probs) == 1 and "'r2'" in probs[0] and "bad-magic" in probs[0]
    assert table.counters()["bad-magic"] == 100
    for _ in range(10):
        table.receive(state_key(FLEET, "r2"), b"garbage!")
    assert table.drain_new_problems() == []  # already reported
    table.receive(state_key(FLEET, "r3"), b"garbage!")  # another robot
    table.receive(state_key(FLEET, "r2"), b"aS")  # another reason
    probs = table.drain_new_problems()
    assert len(probs) == 2
    assert any("'r3'" in p and "bad-magic" in p for p in probs)
    assert any("'r2'" in p and "truncated" in p for p in probs)
    assert table.drain_new_problems() == []


def test_problem_reports_are_bounded(clock):
    t = NeighbourTable("r1", FLEET, clock=clock, max_problems=5)
    for i in range(50):
        t.receive(state_key(FLEET, f"g{i}"), b"junk")
    probs = t.drain_new_problems()
    assert len(probs) == 6 and "only counted" in probs[-1]
    assert t.counters()["bad-magic"] == 50


def test_table_full(clock):
    t = NeighbourTable("r1", FLEET, clock=clock, max_robots=2)
    assert feed(t, msg("a")) and feed(t, msg("b"))
    assert feed(t, msg("c")) is None
    assert t.counters()["table-full"] == 1
    assert feed(t, msg("a", seq=2))  # known robots still update


def test_constructor_validates():
    with pytest.raises(ValueError):
        NeighbourTable("bad id", FLEET)
    with pytest.raises(ValueError):
        NeighbourTable("r1", FLEET, stale_after=2.0, forget_after=1.0)


def test_thread_safe_under_concurrent_feeding(table):
    n_threads, n_msgs = 4, 300
    errors: list[BaseException] = []

    def worker(k: int) -> None:
        try:
            rid = f"t{k}"
            for i in range(n_msgs):
                feed(table, msg(rid, seq=i))
                table.receive(state_key(FLEET, rid), b"junk")
                if i % 50 == 0:
                    table.snapshot()
                    table.set_alive(rid, True)
        except BaseException as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(n_threads)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=30)
    assert not errors
    assert table.stats()["accepted"] == n_threads * n_msgs
    assert table.counters()["bad-magic"] == n_threads * n_msgs
    assert len(table.drain_new_problems()) == n_threads
    assert [s.seq for s in map(table.latest, [f"t{k}" for k in range(n_threads)])] == [n_msgs - 1] * n_threads
