"""Conflict sets from observed pose and heading, and the decentralized σ over them.

agentd.priority.conflict (membership, progress) and agentd.priority.sigma (turn order with
commitments), checked on a square zone against hand geometry, and for agreement: every robot ranks
the same observed states, whatever order it lists them in.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agentd.core.types import Footprint, Pose, RobotState, Twist
from agentd.priority.conflict import Fleet, progress_to_point, zone_view
from agentd.priority.sigma import COMMIT_DECEL, conflict_order, valuations
from agentd.world import ConflictZone

FP = Footprint(0.5, 0.43)
DETECT = 3.0
TOL = math.radians(75.0)
# 2 m square, centroid (5, 5)
ZONE = ConflictZone("door", np.array([[4.0, 4.0], [6.0, 4.0], [6.0, 6.0], [4.0, 6.0]]), "junction")
# 4 m square, centroid (6, 6), for commitment tests (room for two robots inside)
BIG = ConflictZone("hall", np.array([[4.0, 4.0], [8.0, 4.0], [8.0, 8.0], [4.0, 8.0]]), "junction")

EAST, NORTH, WEST, SOUTH = 0.0, math.pi / 2, math.pi, -math.pi / 2


def rs(rid: str, x: float, y: float, theta: float, v: float = 0.0, vmax: float = 1.0) -> RobotState:
    return RobotState(rid, Pose(x, y, theta), Twist(v, 0.0, 0.0), FP, vmax)


def members(states: list[RobotState], zone: ConflictZone = ZONE) -> list[str]:
    fleet = Fleet.of(states)
    view = zone_view(zone, fleet, DETECT, TOL)
    return [fleet.ids[i] for i in np.flatnonzero(view.member)]


def order_ids(
    states: list[RobotState], zone: ConflictZone = ZONE, prev: tuple[str, ...] = ()
) -> tuple[str, ...] | None:
    fleet = Fleet.of(states)
    c = conflict_order(zone, fleet, DETECT, TOL, prev)
    return None if c is None else tuple(fleet.ids[i] for i in c.order)


# --------------------------------------------------------------------------- membership


@pytest.mark.parametrize("theta", [EAST, NORTH, WEST, SOUTH, 2.5])
def test_inside_is_member_whatever_the_heading(theta: float) -> None:
    fleet = Fleet.of([rs("a", 5.3, 4.6, theta)])
    view = zone_view(ZONE, fleet, DETECT, TOL)
    assert view.inside.tolist() == [True]
    assert view.distance.tolist() == [0.0]
    assert view.member.tolist() == [True]


def test_outside_near_facing_the_zone_is_member() -> None:
    fleet = Fleet.of([rs("a", 2.0, 5.0, EAST), rs("b", 5.0, 8.5, SOUTH), rs("c", 2.5, 2.5, math.pi / 4)])
    view = zone_view(ZONE, fleet, DETECT, TOL)
    assert view.inside.tolist() == [False, False, False]
    np.testing.assert_allclose(view.distance, [2.0, 2.5, math.hypot(1.5, 1.5)], atol=1e-12)
    assert view.member.tolist() == [True, True, True]


@pytest.mark.parametrize("theta", [WEST, NORTH, SOUTH, EAST + math.radians(80), EAST - math.radians(80)])
def test_same_pose_facing_away_is_not_member(theta: float) -> None:
    assert members([rs("a", 2.0, 5.0, theta)]) == []


def test_heading_tolerance_boundary() -> None:
    assert members([rs("a", 2.0, 5.0, math.radians(70))]) == ["a"]
    assert members([rs("a", 2.0, 5.0, math.radians(-70))]) == ["a"]
    assert members([rs("a", 2.0, 5.0, math.radians(80))]) == []


def test_beyond_detect_dist_is_not_member() -> None:
    assert members([rs("far", 0.5, 5.0, EAST)]) == []  # 3.5 m from the zone
    assert members([rs("edge", 1.0, 5.0, EAST)]) == ["edge"]  # exactly detect_dist
    assert members([rs("near", 1.1, 5.0, EAST)]) == ["near"]


def test_speed_does_not_matter_for_membership() -> None:
    waiting = [rs("a", 2.0, 5.0, EAST, v=0.0), rs("b", 5.0, 5.0, WEST, v=0.0), rs("c", 2.0, 5.0, WEST, v=0.0)]
    moving = [rs("a", 2.0, 5.0, EAST, v=1.5), rs("b", 5.0, 5.0, WEST, v=2.0), rs("c", 2.0, 5.0, WEST, v=1.0)]
    assert members(waiting) == members(moving) == ["a", "b"]
    # a robot waiting at v = 0 in front of the zone is in the conflict and gets a turn
    assert order_ids([rs("w", 3.0, 5.0, EAST, v=0.0)]) == ("w",)


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(-2.0, 12.0),
    y=st.floats(-2.0, 12.0),
    theta=st.floats(-math.pi, math.pi),
    v1=st.floats(0.0, 3.0),
    v2=st.floats(-1.0, 3.0),
)
def test_membership_is_independent_of_speed(x: float, y: float, theta: float, v1: float, v2: float) -> None:
    assert members([rs("a", x, y, theta, v=v1)]) == members([rs("a", x, y, theta, v=v2)])


def test_empty_fleet() -> None:
    fleet = Fleet.of([])
    view = zone_view(ZONE, fleet, DETECT, TOL)
    assert view.member.shape == (0,) and view.inside.shape == (0,)
    assert conflict_order(ZONE, fleet, DETECT, TOL) is None
    assert order_ids([rs("away", 2.0, 5.0, WEST)]) is None


# --------------------------------------------------------------------------- progress


def test_progress_to_point_signed() -> None:
    fleet = Fleet.of([rs("a", 0.0, 0.0, EAST), rs("b", 0.0, 0.0, WEST), rs("c", 0.0, 0.0, NORTH)])
    s = progress_to_point(fleet, np.array([3.0, 4.0]))
    np.testing.assert_allclose(s, [5.0, -5.0, 5.0])
    # small heading changes do not change the distance (unlike a projection)
    tilted = Fleet.of([rs("a", 0.0, 0.0, EAST + 0.2), rs("b", 0.0, 0.0, EAST - 0.2)])
    np.testing.assert_allclose(progress_to_point(tilted, np.array([3.0, 0.0])), [3.0, 3.0])


def test_valuations_decrease_with_time_to_point() -> None:
    z = valuations(np.array([0.0, 1.0, 2.0, -1.0, 2.0]), np.array([1.0, 1.0, 1.0, 1.0, 2.0]))
    np.testing.assert_allclose(z, [1.0, math.exp(-1), math.exp(-2), math.e, math.exp(-1)])


# --------------------------------------------------------------------------- σ


def test_closer_robot_ranks_first() -> None:
    far = rs("a", 1.5, 5.0, EAST)  # 3.5 m to the centroid
    near = rs("b", 5.0, 2.5, NORTH)  # 2.5 m
    assert order_ids([far, near]) == ("b", "a")
    assert order_ids([near, far]) == ("b", "a")
    # swap the positions and the order swaps: it is the geometry, not the id
    far2 = rs("b", 1.5, 5.0, EAST)
    near2 = rs("a", 5.0, 2.5, NORTH)
    assert order_ids([far2, near2]) == ("a", "b")


def test_faster_robot_with_equal_distance_ranks_first() -> None:
    slow = rs("a", 2.0, 5.0, EAST, vmax=1.0)
    fast = rs("b", 8.0, 5.0, WEST, vmax=2.0)
    assert order_ids([slow, fast]) == ("b", "a")


def test_ties_broken_by_id() -> None:
    west = rs("r2", 2.0, 5.0, EAST)
    east = rs("r1", 8.0, 5.0, WEST)
    north = rs("r3", 5.0, 8.0, SOUTH)
    assert order_ids([west, east, north]) == ("r1", "r2", "r3")
    assert order_ids([north, west, east]) == ("r1", "r2", "r3")


def test_robot_that_cleared_the_zone_is_dropped_and_the_rest_move_up() -> None:
    y, z = rs("y", 2.0, 5.0, EAST), rs("z", 1.2, 5.0, EAST)
    before = order_ids([rs("x", 5.5, 5.0, EAST, v=1.0), y, z])
    assert before == ("x", "y", "z")
    after = order_ids([rs("x", 7.0, 5.0, EAST, v=1.0), y, z], prev=("x",))
    assert after == ("y", "z")
    fleet = Fleet.of([rs("x", 7.0, 5.0, EAST, v=1.0), y, z])
    c = conflict_order(ZONE, fleet, DETECT, TOL, ("x",))
    assert c is not None and c.order.index(1) == 0  # y is now first


def test_committed_robots_keep_their_order() -> None:
    a = rs("a", 6.0, 4.2, NORTH, v=0.5)  # inside, 1.8 m to the centroid
    b = rs("b", 4.5, 6.0, EAST, v=0.5)  # inside, 1.5 m: the valuation ranks b first
    assert order_ids([a, b], BIG) == ("b", "a")
    assert order_ids([a, b], BIG, prev=("a", "b")) == ("a", "b")
    assert order_ids([b, a], BIG, prev=("a", "b")) == ("a", "b")
    c = conflict_order(BIG, Fleet.of([a, b]), DETECT, TOL, ("a", "b"))
    assert c is not None and c.committed.tolist() == [True, True]


def test_newcomer_joins_behind_the_committed_robots() -> None:
    a = rs("a", 6.0, 4.2, NORTH, v=0.5)  # committed (inside), ζ = e^-1.8
    b = rs("b", 4.5, 6.0, EAST, v=0.5)  # committed (inside), ζ = e^-1.5
    # newcomer outside at rest 0.5 m before the zone, fast: ζ = e^-(2.5/10), higher than both
    c = rs("c", 6.0, 3.5, NORTH, v=0.0, vmax=10.0)
    assert order_ids([c, a, b], BIG, prev=("a", "b")) == ("a", "b", "c")
    assert order_ids([c, a, b], BIG, prev=("b", "a")) == ("b", "a", "c")
    # a committed robot not seen committed last cycle still joins ahead of the waiting ones
    assert order_ids([c, a, b], BIG, prev=("a",)) == ("a", "b", "c")
    # the same three robots, none committed (all outside at rest): the valuation puts c first
    a_out = rs("a", 6.0, 2.2, NORTH)
    b_out = rs("b", 2.5, 6.0, EAST)
    assert order_ids([c, a_out, b_out], BIG, prev=("a", "b")) == ("c", "b", "a")


def test_unable_to_stop_before_the_zone_is_committed() -> None:
    d = 0.5
    v_fast = math.sqrt(2 * COMMIT_DECEL * d) + 0.1  # cannot stop within 0.5 m
    fleet = Fleet.of([rs("fast", 5.0, 4.0 - d, NORTH, v=v_fast), rs("slow", 4.0 - d, 5.0, EAST, v=0.2)])
    c = conflict_order(ZONE, fleet, DETECT, TOL)
    assert c is not None
    assert c.committed.tolist() == [True, False]


def test_robot_that_left_is_dropped_from_prev_committed() -> None:
    gone = rs("a", 7.0, 5.0, EAST, v=1.0)
    inside = rs("b", 5.2, 5.0, NORTH, v=0.5)
    assert order_ids([gone, inside], prev=("a", "b")) == ("b",)
    assert order_ids([inside], prev=("ghost", "b")) == ("b",)  # unknown ids are ignored


def test_a_robot_backing_up_gives_up_its_commitment_and_recommits_behind() -> None:
    # a committed first, b committed second, both inside; a backs off the jamb (reversing)
    a_back = rs("a", 6.0, 4.2, NORTH, v=-0.25)
    b = rs("b", 4.5, 6.0, EAST, v=0.5)
    fleet = Fleet.of([a_back, b])
    c = conflict_order(BIG, fleet, DETECT, TOL, ("a", "b"))
    assert c is not None and c.committed.tolist() == [False, True]
    assert tuple(fleet.ids[i] for i in c.order) == ("b", "a")
    # it re-commits once it drives on, behind b, which kept its commitment meanwhile
    a_on = rs("a", 6.0, 4.1, NORTH, v=0.3)
    assert order_ids([a_on, b], BIG, prev=("b",)) == ("b", "a")
    # an observer that starts watching now, without that history, ranks them the same way:
    # both new to it, b nearer the conflict point
    assert order_ids([a_on, b], BIG) == ("b", "a")
    # creeping backwards slower than REVERSE_SPEED (or speed noise on a standing robot) is not backing up
    a_creep = rs("a", 6.0, 4.2, NORTH, v=-0.05)
    assert order_ids([a_creep, b], BIG, prev=("a", "b")) == ("a", "b")


# --------------------------------------------------------------------------- agreement

grid = st.integers(min_value=0, max_value=24).map(lambda i: i * 0.5 - 1.0)  # coarse: exact ties
headings = st.one_of(
    st.sampled_from([EAST, NORTH, WEST, SOUTH, math.pi / 4, -3 * math.pi / 4]),
    st.floats(-math.pi, math.pi),
)


@st.composite
def fleets(draw: st.DrawFn) -> list[RobotState]:
    n = draw(st.integers(min_value=2, max_value=8))
    ids = draw(st.lists(st.sampled_from([f"r{i}" for i in range(12)]), min_size=n, max_size=n, unique=True))
    out = []
    for rid in ids:
        out.append(
            rs(
                rid,
                draw(grid),
                draw(grid),
                draw(headings),
                v=draw(st.sampled_from([0.0, 0.5, 1.0, 2.0])),
                vmax=draw(st.sampled_from([0.5, 1.0, 2.0])),
            )
        )
    return out


@settings(max_examples=300, deadline=None)
@given(states=fleets(), perm_seed=st.integers(0, 2**32 - 1), prev_seed=st.integers(0, 2**32 - 1))
def test_every_robot_computes_the_same_order(
    states: list[RobotState], perm_seed: int, prev_seed: int
) -> None:
    rng = np.random.default_rng(prev_seed)
    ids = [s.robot_id for s in states]
    prev = tuple(rng.permutation(ids)[: rng.integers(0, len(ids) + 1)].tolist())
    reference = order_ids(states, ZONE, prev)
    # each robot lists itself first (as agentd.priority.policy does) ...
    for k in range(len(states)):
        rotated = states[k:] + states[:k]
        assert order_ids(rotated, ZONE, prev) == reference
    # ... and any other listing gives the same order too
    perm = np.random.default_rng(perm_seed).permutation(len(states))
    assert order_ids([states[j] for j in perm], ZONE, prev) == reference
    if reference is not None:
        assert len(set(reference)) == len(reference)
        assert set(reference) == set(members(states))


def test_valuation_ranks_by_arrival_time_for_slow_robots() -> None:
    # regression: valuations were clipped at 50 s, so slow robots far out tied and fell to the id rule
    far = rs("a", 5.0, 8.9, SOUTH, vmax=0.05)  # 3.9 m to the centroid: 78 s
    near = rs("b", 5.0, 2.0, NORTH, vmax=0.05)  # 3.0 m: 60 s
    assert order_ids([far, near]) == ("b", "a")
    z = valuations(np.array([3.0, 3.9]), np.array([0.05, 0.05]))
    assert z[0] > z[1]


def test_a_head_on_zone_turns_round_once_per_batch() -> None:
    """While a robot crosses the zone eastward, a westbound robot waiting closer to it than an
    eastbound one still comes after it: the flow is not turned round for one robot at a time."""
    crossing = rs("c", 5.0, 5.0, EAST, v=1.0)  # inside, committed
    west = rs("a", 6.8, 5.0, WEST)  # 0.8 m from the zone, heading into it against the flow
    east = rs("b", 2.5, 5.0, EAST)  # 1.5 m from the zone, with the flow
    assert order_ids([crossing, west, east]) == ("c", "b", "a")
    # with no robot in the zone, the closest goes first whatever its direction
    assert order_ids([west, east]) == ("a", "b")
