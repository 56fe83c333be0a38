"""Episode metrics on hand-built trajectories (DESIGN.md §3 definitions)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from agentd.core.types import Footprint
from agentd.sim.metrics import (
    CYCLE_MS_KEY,
    METRIC_NAMES,
    aggregate,
    arrival_indices,
    collision_events,
    deadlocked,
    episode_metrics,
    gap_crossing_times,
    public_metrics,
    sigma_agreement,
    sigma_disagreements,
)
from agentd.sim.record import EpisodeRecord

DT = 0.025
SQ = Footprint(1.0, 1.0)


def make_rec(
    xy: np.ndarray,
    goals: np.ndarray | None = None,
    speeds: np.ndarray | None = None,
    walls: np.ndarray | None = None,
    theta: np.ndarray | None = None,
    **kw,
) -> EpisodeRecord:
    """Record from base-link positions ``xy`` (T+1, N, 2); goals default to the final positions."""
    xy = np.asarray(xy, dtype=float)
    t1, n = xy.shape[:2]
    th = np.zeros((t1, n)) if theta is None else theta
    poses = np.concatenate([xy, th[..., None]], axis=-1)
    if speeds is None:
        speeds = np.zeros((t1, n))
        speeds[1:] = np.linalg.norm(np.diff(xy, axis=0), axis=-1) / DT
    return EpisodeRecord(
        dt=DT,
        robot_ids=[f"r{i}" for i in range(n)],
        footprints=kw.pop("footprints", [SQ] * n),
        goals=xy[-1] if goals is None else np.asarray(goals, dtype=float),
        poses=poses,
        speeds=speeds,
        walls=np.zeros((0, 4)) if walls is None else walls,
        time_limit=kw.pop("time_limit", 75.0),
        ended_by=kw.pop("ended_by", "all_arrived"),
        **kw,
    )


def head_on(distances: list[float]) -> np.ndarray:
    """Two robots on the x axis, symmetric about 0, at the given centre distances."""
    d = np.asarray(distances, dtype=float)
    xy = np.zeros((len(d), 2, 2))
    xy[:, 0, 0] = -d / 2
    xy[:, 1, 0] = d / 2
    return xy


# --------------------------------------------------------------------------- collisions


def test_head_on_touch_separate_touch_counts_two() -> None:
    # 1 × 1 squares: contact iff distance < 1
    rec = make_rec(head_on([3.0, 2.0, 1.5, 0.9, 0.8, 0.9, 1.5, 0.9, 0.95, 2.0]))
    m = episode_metrics(rec)
    assert m["collisions"] == 2.0
    assert m["success"] == 0.0
    ev = collision_events(rec)
    assert [(e.step, e.kind, e.a, e.b) for e in ev] == [(3, "robot", 0, 1), (7, "robot", 0, 1)]
    assert ev[0].x == pytest.approx(0.0) and ev[0].t == pytest.approx(3 * DT)


def test_contact_at_start_counts_once_and_touching_is_free() -> None:
    assert episode_metrics(make_rec(head_on([0.9, 0.9, 0.9, 2.0, 0.9])))["collisions"] == 2.0
    assert episode_metrics(make_rec(head_on([3.0, 1.0, 1.0, 3.0])))["collisions"] == 0.0


def test_wall_rising_edges_add_to_robot_contacts() -> None:
    wall = np.array([[2.0, -5.0, 2.0, 5.0]])
    x = np.array([0.0, 1.0, 1.6, 1.7, 1.0, 1.6, 0.0])  # half-width 0.5: contact iff x > 1.5
    xy = np.zeros((len(x), 2, 2))
    xy[:, 0, 0] = x
    xy[:, 1] = [[-5.0, 3.0]]
    xy[[2, 3], 1] = [[1.0, 0.8], [1.0, 0.8]]  # robot 1 overlaps robot 0 at samples 2..3 (one contact)
    m = episode_metrics(make_rec(xy, walls=wall))
    assert m["collisions"] == 3.0  # wall twice, robot once
    kinds = sorted(e.kind for e in collision_events(make_rec(xy, walls=wall)))
    assert kinds == ["robot", "wall", "wall"]


def test_success_false_with_one_collision_and_true_without() -> None:
    n_t = 81
    xy = np.zeros((n_t, 2, 2))
    xy[:, 0, 0] = np.linspace(-5.0, -1.0, n_t)
    xy[:, 1, 0] = np.linspace(5.0, 1.0, n_t)
    ok = episode_metrics(make_rec(xy))
    assert ok["success"] == 1.0 and ok["collisions"] == 0.0
    xy[40:43, 1] = xy[40:43, 0] + [0.5, 0.0]  # robot 1 jumps onto robot 0 for 3 samples
    bad = episode_metrics(make_rec(xy))
    assert bad["collisions"] == 1.0
    assert bad["success"] == 0.0
    assert bad["makespan_s"] is None


# --------------------------------------------------------------------------- arrival, makespan, still


def test_makespan_is_last_arrival() -> None:
    n_t = 121
    xy = np.zeros((n_t, 2, 2))
    xy[:, 1, 1] = 5.0
    xy[:, 0, 0] = np.minimum(np.arange(n_t), 40) * 0.1  # reaches its goal x = 4 at sample 40
    xy[:, 1, 0] = np.minimum(np.arange(n_t), 100) * 0.05  # reaches x = 5 at sample 100
    goals = np.array([[4.0, 0.0], [5.0, 5.0]])
    rec = make_rec(xy, goals=goals, success_radius=1e-6)
    np.testing.assert_array_equal(arrival_indices(rec), [40, 100])
    m = episode_metrics(rec)
    assert m["success"] == 1.0
    assert m["makespan_s"] == pytest.approx(100 * DT)
    # with the default 0.5 m radius robot 1 arrives at sample 91 (4.55 m: first 4.5 < x)
    assert episode_metrics(make_rec(xy, goals=goals))["makespan_s"] == pytest.approx(91 * DT)


def test_not_arriving_before_time_limit_fails() -> None:
    xy = np.zeros((81, 1, 2))
    xy[:, 0, 0] = np.linspace(0.0, 4.0, 81)
    m = episode_metrics(make_rec(xy, time_limit=1.0))  # arrives at ~sample 71 = 1.775 s
    assert m["success"] == 0.0 and m["makespan_s"] is None
    m = episode_metrics(make_rec(xy, goals=np.array([[20.0, 0.0]]), ended_by="time_limit"))
    assert m["success"] == 0.0


def test_time_still_one_second_before_arrival() -> None:
    n_t = 121
    speeds = np.zeros((n_t, 2))
    speeds[41:80] = 0.5  # still at samples 1..40 (40 samples), moving 41..79, arrived at 80
    xy = np.zeros((n_t, 2, 2))
    xy[:, 1, 1] = 3.0
    xy[:80, :, 0] = -10.0  # far from the goal until sample 80, then on it
    goals = np.array([[0.0, 0.0], [0.0, 3.0]])
    m = episode_metrics(make_rec(xy, goals=goals, speeds=speeds))
    assert m["time_still_s"] == pytest.approx(1.0, abs=1e-12)  # samples after arrival do not count
    speeds[1:41, 1] = 0.5  # robot 1 never still: robot mean halves
    m = episode_metrics(make_rec(xy, goals=goals, speeds=speeds))
    assert m["time_still_s"] == pytest.approx(0.5, abs=1e-12)
    speeds[:, 0] = 0.005  # below 0.01 m/s counts as still: 79 samples (1..79)
    m = episode_metrics(make_rec(xy, goals=goals, speeds=speeds))
    assert m["time_still_s"] == pytest.approx(79 * DT / 2)


def test_time_still_counts_whole_episode_for_robot_that_never_arrives() -> None:
    xy = np.zeros((41, 1, 2))
    m = episode_metrics(make_rec(xy, goals=np.array([[9.0, 0.0]]), speeds=np.zeros((41, 1))))
    assert m["time_still_s"] == pytest.approx(40 * DT)


def test_delta_v_and_velocity_changes_on_hand_profile() -> None:
    prof = np.array([0.0, 0.05, 0.3, 0.3, 0.1, 0.1, 0.15, 0.0, 0.1])
    # |Δ| = 0.05, 0.25, 0, 0.2, 0, 0.05, 0.15, 0.1 → sum 0.8; > 0.1: 0.25, 0.2, 0.15 (0.1 is not >) → 3
    speeds = np.column_stack([prof, np.zeros_like(prof)])
    xy = np.zeros((len(prof), 2, 2))
    xy[:, 1, 1] = 5.0
    m = episode_metrics(make_rec(xy, speeds=speeds))
    assert m["delta_v"] == pytest.approx(0.8 / 2)
    assert m["velocity_changes"] == pytest.approx(3 / 2)


# --------------------------------------------------------------------------- flow rate


def _three_through_gap(t_cross: list[float], y: float = 0.0) -> np.ndarray:
    t = np.arange(201) * DT  # 5 s
    xy = np.zeros((len(t), 3, 2))
    for i, tc in enumerate(t_cross):
        xy[:, i, 0] = 1.0 * (t - tc)  # 1 m/s along +x, at x = 0 when t = tc
        xy[:, i, 1] = y + 3.0 * i  # far apart laterally ... but within a long gap line
    return xy


def test_flow_rate_known_crossings() -> None:
    xy = _three_through_gap([1.01, 2.01, 3.01])
    gap = ((0.0, -1.0), (0.0, 10.0))
    rec = make_rec(xy, gap_line=gap, gap_width=1.0)
    np.testing.assert_allclose(gap_crossing_times(rec), [1.01, 2.01, 3.01], atol=1e-9)
    assert episode_metrics(rec)["flow_rate"] == pytest.approx((3 - 1) / (1.0 * 2.0))
    assert episode_metrics(make_rec(xy, gap_line=gap, gap_width=2.0))["flow_rate"] == pytest.approx(0.5)


def test_flow_rate_none_cases() -> None:
    xy = _three_through_gap([1.01, 2.01, 3.01])
    assert episode_metrics(make_rec(xy))["flow_rate"] is None  # no gap
    short = ((0.0, -1.0), (0.0, 4.0))  # robot 2 (y = 6) passes beside the gap
    rec = make_rec(xy, gap_line=short, gap_width=1.0)
    assert np.isnan(gap_crossing_times(rec)[2])
    assert episode_metrics(rec)["flow_rate"] is None
    one = make_rec(xy[:, :1], gap_line=short, gap_width=1.0)
    assert episode_metrics(one)["flow_rate"] is None  # N = 1


# --------------------------------------------------------------------------- σ agreement


def test_sigma_agreement_two_of_three() -> None:
    ids = ["a", "b", "c"]
    views = [
        [{"z": ("a", "b")}, {"z": ("a", "b")}, {}],  # agree
        [{"z": ("a", "b")}, {"z": ("b", "a")}, {}],  # disagree
        [{"z": ("b", "a")}, {"z": ("b", "a")}, {}],  # agree
        [{"z": ("a",)}, {}, {}],  # one member holding a view: not counted
        [{}, {}, {}],  # nobody in conflict: not counted
    ]
    assert sigma_agreement(views, ids) == pytest.approx(2 / 3)
    # a member without a view disagrees: c is listed by a and b but holds nothing
    views2 = [[{"z": ("a", "b", "c")}, {"z": ("a", "b", "c")}, {}]]
    assert sigma_agreement(views2, ids) == 0.0
    # two zones at one step are two pairs
    views3 = [[{"z": ("a", "b"), "w": ("a", "c")}, {"z": ("a", "b")}, {"w": ("a", "c")}]]
    assert sigma_agreement(views3, ids) == 1.0
    assert sigma_agreement([], ids) is None
    assert sigma_agreement([[{}, {}, {}]], ids) is None


def test_sigma_disagreements_say_where_and_what_kind() -> None:
    ids = ["a", "b", "c"]
    views = [
        [{"z": ("a", "b")}, {"z": ("a", "b")}, {}],  # agree
        [{"z": ("a", "b")}, {"z": ("b", "a")}, {}],  # order: the same robots, another order
        [{"z": ("a", "b", "c")}, {"z": ("a", "b", "c")}, {}],  # membership: c holds no view
        [{"z": ("a", "b")}, {"z": ("a", "b", "c")}, {"z": ("a", "b", "c")}],  # membership: a leaves c out
        [{"z": ("a",)}, {}, {}],  # not counted
    ]
    counted, bad = sigma_disagreements(views, ids)
    assert counted == 4
    kinds = [(d.step, d.zone, d.kind) for d in bad]
    assert kinds == [(1, "z", "order"), (2, "z", "membership"), (3, "z", "membership")]
    assert bad[0].orders == {"a": ("a", "b"), "b": ("b", "a")}
    assert sigma_agreement(views, ids) == 0.25  # 1 of the 4 counted agrees
    assert sigma_disagreements([], ids) == (0, [])
    # who goes first: a and b each put themselves first at step 1; at steps 2 and 3 all agree on a
    assert [d.first_differs for d in bad] == [True, False, False]
    assert [d.claim_first for d in bad] == [("a", "b"), ("a",), ("a",)]
    assert [d.both_ahead for d in bad] == [(("a", "b"),), (), ()]


def test_a_disagreement_behind_the_first_turn_is_told_apart() -> None:
    ids = ["a", "b", "c"]
    views = [[{"z": ("a", "b", "c")}, {"z": ("a", "c", "b")}, {"z": ("a", "b", "c")}]]
    _, (d,) = sigma_disagreements(views, ids)
    assert d.kind == "order" and not d.first_differs and d.claim_first == ("a",)
    views = [[{"z": ("b", "a", "c")}, {"z": ("a", "b", "c")}, {"z": ("a", "b", "c")}]]
    _, (d,) = sigma_disagreements(views, ids)
    assert d.first_differs and d.claim_first == ()  # a thinks b goes first, b thinks a does
    assert d.both_ahead == ()  # ... so both would wait: not a pair that would both go
    # b and c each put themselves ahead of the other, behind a: both would go second
    views = [[{"z": ("a", "b", "c")}, {"z": ("a", "b", "c")}, {"z": ("a", "c", "b")}]]
    _, (d,) = sigma_disagreements(views, ids)
    assert not d.first_differs and d.claim_first == ("a",) and d.both_ahead == (("b", "c"),)


def test_sigma_agreement_in_episode_metrics() -> None:
    xy = np.zeros((3, 2, 2))
    xy[:, 1, 1] = 4.0
    views = [[{"z": ("r0", "r1")}, {"z": ("r0", "r1")}], [{"z": ("r0", "r1")}, {"z": ("r1", "r0")}]]
    assert episode_metrics(make_rec(xy, sigma_views=views))["sigma_agreement"] == 0.5
    assert episode_metrics(make_rec(xy))["sigma_agreement"] is None


# --------------------------------------------------------------------------- deadlock


def test_deadlocked_rule() -> None:
    w, n = 101, 3
    pos = np.zeros((w, n, 2))
    pos[:, 0, 0] = np.linspace(0.0, 0.2, w)  # 0.2 m < 0.25
    pos[:, 1, 0] = np.linspace(0.0, 0.24, w)
    pos[:, 2, 0] = np.linspace(0.0, 3.0, w)  # moving, but arrived (inactive)
    assert deadlocked(pos, np.array([True, True, False]))
    assert not deadlocked(pos, np.array([True, True, True]))  # robot 2 moves
    assert not deadlocked(pos, np.array([False, False, False]))  # nobody active
    # jitter back and forth: net 0 m but path length 100 × 0.01 = 1 m → moving
    jit = np.zeros((w, 1, 2))
    jit[1::2, 0, 0] = 0.01
    assert not deadlocked(jit, np.array([True]))
    assert deadlocked(jit * 0.2, np.array([True]))  # path 0.2 m
    assert not deadlocked(pos[:1], np.array([True, True, False]))  # too short a window


def test_deadlock_flag_from_record() -> None:
    xy = np.zeros((3, 1, 2))
    assert episode_metrics(make_rec(xy, ended_by="deadlock"))["deadlock"] == 1.0
    assert episode_metrics(make_rec(xy))["deadlock"] == 0.0


# --------------------------------------------------------------------------- shape of the output


def test_keys_cycle_ms_and_overruns() -> None:
    xy = np.zeros((5, 2, 2))
    xy[:, 1, 1] = 3.0
    ms = np.array([[1.0, np.nan], [2.0, 3.0], [4.0, np.nan], [5.0, np.nan]])
    m = episode_metrics(make_rec(xy, decide_ms=ms, overruns=0.25))
    assert set(m) == {*METRIC_NAMES, CYCLE_MS_KEY}
    assert list(public_metrics(m)) == list(METRIC_NAMES)
    assert m["cycle_ms_p50"] == pytest.approx(3.0)
    assert m["cycle_ms_p99"] == pytest.approx(np.percentile([1, 2, 3, 4, 5], 99))
    assert m["overrun_share"] == 0.25
    plain = episode_metrics(make_rec(xy))
    assert plain["overrun_share"] is None and plain["cycle_ms_p50"] is None
    assert all(isinstance(v, float) or v is None for v in public_metrics(plain).values())


def test_aggregate_means_and_successful_only() -> None:
    eps = [
        {
            **dict.fromkeys(METRIC_NAMES),
            "success": 1.0,
            "collisions": 0.0,
            "makespan_s": 10.0,
            "flow_rate": 2.0,
        },
        {
            **dict.fromkeys(METRIC_NAMES),
            "success": 1.0,
            "collisions": 0.0,
            "makespan_s": 20.0,
            "flow_rate": None,
        },
        {
            **dict.fromkeys(METRIC_NAMES),
            "success": 0.0,
            "collisions": 3.0,
            "makespan_s": 99.0,
            "flow_rate": 9.0,
        },
    ]
    for e, ms in zip(eps, ([1.0, 2.0, 3.0], [100.0], []), strict=True):
        e["time_still_s"] = 1.0
        e[CYCLE_MS_KEY] = np.array(ms)
    agg = aggregate(eps)
    assert agg["episodes"] == 3
    assert agg["success"] == pytest.approx(2 / 3)
    assert agg["collisions"] == pytest.approx(1.0)
    assert agg["makespan_s"] == pytest.approx(15.0)  # the failed episode's 99 s is ignored
    assert agg["flow_rate"] == pytest.approx(2.0)
    assert agg["time_still_s"] == 1.0
    assert agg["sigma_agreement"] is None
    assert agg["cycle_ms_p50"] == pytest.approx(2.5)  # pooled [1, 2, 3, 100], not mean of medians
    assert CYCLE_MS_KEY not in agg
    failed = aggregate([eps[2]])
    assert failed["makespan_s"] is None and failed["flow_rate"] is None
    assert aggregate([])["episodes"] == 0


def test_aggregate_of_real_episodes() -> None:
    recs = [make_rec(head_on([3.0, 2.0, 0.9, 2.0])), make_rec(head_on([3.0, 2.0, 1.5, 2.0]))]
    agg = aggregate([episode_metrics(r) for r in recs])
    assert agg["success"] == 0.5 and agg["collisions"] == 0.5
    # goals are the final positions (±1 m); at sample 0 the robots are exactly 0.5 m away (not < 0.5)
    assert agg["makespan_s"] == pytest.approx(DT)
    assert set(agg) == {"episodes", *METRIC_NAMES}


def test_timing_smoke_3000_steps_10_robots() -> None:
    """Prints the cost of episode_metrics on a doorway-sized map (no assertion on speed)."""
    rng = np.random.default_rng(0)
    t1, n = 3001, 10
    start = np.column_stack([rng.uniform(-7, -2, n), rng.uniform(-3, 3, n)])
    goal = np.column_stack([rng.uniform(2, 7, n), rng.uniform(-3, 3, n)])
    s = np.linspace(0.0, 1.0, t1)[:, None, None]
    xy = start + (goal - start) * s + rng.normal(0, 0.005, (t1, n, 2))
    walls = np.array(
        [[-10, -6, 10, -6], [10, -6, 10, 6], [10, 6, -10, 6], [-10, 6, -10, -6]]
        + [[x, y0, x, y1] for x in (-0.5, 0.5) for (y0, y1) in ((-6, -0.5), (0.5, 6))]
        + [[-0.5, -0.5, 0.5, -0.5], [-0.5, 0.5, 0.5, 0.5]]
        + [[-10 + k, -6, -10 + k, -5.8] for k in range(11)],
        dtype=float,
    )  # 21 segments
    ids = [f"r{i}" for i in range(n)]
    views = [[{"door": tuple(ids[:3])} if i < 3 else {} for i in range(n)] for _ in range(t1 - 1)]
    rec = make_rec(
        xy,
        goals=goal,
        walls=walls,
        footprints=[Footprint(0.5, 0.43)] * n,
        decide_ms=rng.uniform(0.5, 3.0, (t1 - 1, n)),
        sigma_views=views,
        gap_line=((0.0, -0.5), (0.0, 0.5)),
        gap_width=1.0,
    )
    episode_metrics(rec)
    t0 = time.perf_counter()
    for _ in range(5):
        m = episode_metrics(rec)
    dt = (time.perf_counter() - t0) / 5
    assert m["sigma_agreement"] == 1.0
    print(f"episode_metrics 3000 steps x 10 robots, 21 walls, with sigma views: {dt * 1e3:.1f} ms")
