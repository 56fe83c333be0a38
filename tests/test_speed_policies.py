"""Speed policies (agentd.priority.speed): how a turn σ becomes a speed cap.

``inverse-sigma`` is checked against V_MAX/σ with V_MAX the first robot's gossiped max speed;
``headway`` against the reservation schedule of the module docstring,

    t_1 = s_1 / V_1,   t_q = max(s_q / V_q, t_{q−1} + h_q),   h_q = headway_s + (L_{q−1} + L_q) / (2 V_{q−1}),

re-implemented here from the formula.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from agentd.agent import Memory, Observation, RobotSpec, decide
from agentd.core.config import ConfigError, PriorityConfig, load_robot_config
from agentd.core.types import Pose, RobotState, Twist
from agentd.priority import policy as prio
from agentd.priority.conflict import Fleet
from agentd.priority.sigma import Conflict
from agentd.priority.speed import (
    SPEED_POLICIES,
    ZONE_KIND_POLICY,
    by_zone_kind,
    gated_headway,
    get_speed_policy,
    headway,
    inverse_sigma,
    speed_policy,
)
from agentd.sim.metrics import gap_crossing_times
from agentd.sim.runner import RunSpec, _world, run_trial


def make(
    order: list[int], s: list[float], vmax: list[float], length: list[float] | None = None
) -> tuple[Conflict, Fleet]:
    m = len(s)
    length = length if length is not None else [0.5] * m
    fleet = Fleet(
        ids=tuple(f"r{i}" for i in range(m)),
        xy=np.zeros((m, 2)),
        heading=np.zeros(m),
        speed=np.zeros(m),
        max_speed=np.array(vmax, dtype=float),
        length=np.array(length, dtype=float),
        reversing=np.zeros(m, dtype=bool),
    )
    s_arr = np.array(s, dtype=float)
    conflict = Conflict("z", tuple(order), s_arr, np.exp(-s_arr / fleet.max_speed), np.zeros(m, bool))
    return conflict, fleet


def doc_schedule(conflict: Conflict, fleet: Fleet, headway_s: float) -> dict[int, float]:
    """The docstring's reservation times t_q per fleet index, literally."""
    t: dict[int, float] = {}
    prev = None
    for i in conflict.order:
        own = float(conflict.progress[i]) / float(fleet.max_speed[i])
        if prev is None:
            t[i] = own
        else:
            h = headway_s + (fleet.length[prev] + fleet.length[i]) / (2.0 * fleet.max_speed[prev])
            t[i] = max(own, t[prev] + h)
        prev = i
    return t


# --------------------------------------------------------------------------- inverse-sigma


def test_inverse_sigma_uses_the_first_robots_max_speed() -> None:
    conflict, fleet = make([2, 0, 1], s=[1.0, 2.0, 0.5], vmax=[1.0, 2.0, 1.5])
    assert inverse_sigma(conflict, fleet, 2, 0.3) == pytest.approx(1.5)
    assert inverse_sigma(conflict, fleet, 0, 0.3) == pytest.approx(1.5 / 2)
    assert inverse_sigma(conflict, fleet, 1, 0.3) == pytest.approx(1.5 / 3)
    assert get_speed_policy("inverse-sigma") is inverse_sigma


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_inverse_sigma_property(data: st.DataObject) -> None:
    m = data.draw(st.integers(min_value=2, max_value=8))
    order = data.draw(st.permutations(list(range(m))))
    vmax = data.draw(st.lists(st.floats(0.2, 5.0), min_size=m, max_size=m))
    s = data.draw(st.lists(st.floats(-3.0, 10.0), min_size=m, max_size=m))
    conflict, fleet = make(order, s, vmax)
    for q, me in enumerate(order, start=1):
        assert inverse_sigma(conflict, fleet, me, 0.3) == pytest.approx(vmax[order[0]] / q, rel=1e-12)


# --------------------------------------------------------------------------- headway


def test_headway_hand_example() -> None:
    # V = 1 m/s, L = 0.5 m, headway 0.3 s: t1 = 1, h = 0.3 + 0.5 = 0.8, t2 = max(1.2, 1.8) = 1.8
    conflict, fleet = make([0, 1], s=[1.0, 1.2], vmax=[1.0, 1.0])
    assert headway(conflict, fleet, 0, 0.3) >= 1.0 - 1e-12
    assert headway(conflict, fleet, 1, 0.3) == pytest.approx(1.2 / 1.8)
    # far enough behind: not slowed (own time 5 > 1.8)
    conflict, fleet = make([0, 1], s=[1.0, 5.0], vmax=[1.0, 1.0])
    assert headway(conflict, fleet, 1, 0.3) == pytest.approx(1.0)


def test_headway_uses_the_predecessors_speed_and_both_lengths() -> None:
    # h = 0.5 + (1.0 + 0.6) / (2 · 2.0) = 0.9; t1 = 2/2 = 1, t2 = max(1/1, 1.9) = 1.9
    conflict, fleet = make([0, 1], s=[2.0, 1.0], vmax=[2.0, 1.0], length=[1.0, 0.6])
    assert headway(conflict, fleet, 1, 0.5) == pytest.approx(1.0 / 1.9)


def test_headway_past_the_conflict_point_is_never_capped() -> None:
    conflict, fleet = make([0, 1, 2], s=[2.0, -0.3, 1.0], vmax=[1.0, 1.0, 1.0])
    assert headway(conflict, fleet, 1, 0.3) == math.inf
    conflict, fleet = make([1, 0], s=[0.5, -0.01], vmax=[1.0, 1.0])
    assert headway(conflict, fleet, 1, 0.3) == math.inf


def test_headway_for_a_robot_not_in_the_order_is_uncapped() -> None:
    conflict, fleet = make([0, 1], s=[1.0, 1.0, 1.0], vmax=[1.0, 1.0, 1.0])
    assert headway(conflict, fleet, 2, 0.3) == math.inf


@st.composite
def conflicts(draw: st.DrawFn, allow_passed: bool) -> tuple[Conflict, Fleet, float]:
    m = draw(st.integers(min_value=2, max_value=8))
    order = draw(st.permutations(list(range(m))))
    ahead = st.floats(1e-3, 12.0)  # not denormal-close to the point: s/t must not underflow
    progress = st.one_of(st.floats(-3.0, 0.0), ahead) if allow_passed else ahead
    s = draw(st.lists(progress, min_size=m, max_size=m))
    vmax = draw(st.lists(st.floats(0.2, 4.0), min_size=m, max_size=m))
    length = draw(st.lists(st.floats(0.2, 1.5), min_size=m, max_size=m))
    h = draw(st.floats(0.0, 3.0))
    conflict, fleet = make(order, s, vmax, length)
    return conflict, fleet, h


@settings(max_examples=300, deadline=None)
@given(c=conflicts(allow_passed=True))
def test_headway_spaces_arrivals(c: tuple[Conflict, Fleet, float]) -> None:
    conflict, fleet, h_s = c
    s, v, length = conflict.progress, fleet.max_speed, fleet.length
    caps = {i: headway(conflict, fleet, i, h_s) for i in conflict.order}
    doc = doc_schedule(conflict, fleet, h_s)
    first = conflict.order[0]
    assert caps[first] == math.inf or caps[first] >= v[first] - 1e-9
    for q, i in enumerate(conflict.order):
        if s[i] <= 0.0:
            assert caps[i] == math.inf  # past the conflict point: never capped
            continue
        assert 0.0 < caps[i] <= v[i] * (1 + 1e-12)  # only ever slows down
        if q == 0:
            continue
        prev = conflict.order[q - 1]
        arrival = s[i] / caps[i]
        h = h_s + (length[prev] + length[i]) / (2.0 * v[prev])
        assert arrival >= doc[prev] + h - 1e-9
        if s[prev] > 0.0:  # the predecessor's own arrival under its cap, plus the headway
            assert arrival >= s[prev] / caps[prev] + h - 1e-9


@settings(max_examples=300, deadline=None)
@given(c=conflicts(allow_passed=False))
def test_headway_slows_only_as_much_as_needed(c: tuple[Conflict, Fleet, float]) -> None:
    """With everyone before the conflict point, the cap meets the docstring's t_q exactly."""
    conflict, fleet, h_s = c
    doc = doc_schedule(conflict, fleet, h_s)
    for i in conflict.order:
        cap = headway(conflict, fleet, i, h_s)
        expected = float(conflict.progress[i]) / doc[i]
        assert cap == pytest.approx(expected, rel=1e-9)


# --------------------------------------------------------------------------- headway_from "pass"


def test_headway_from_pass_runs_from_when_the_predecessor_passed() -> None:
    # r0 is 0.4 m past the point at V = 1 m/s: it passed 0.4 s ago; h = 0.3 + 0.5 = 0.8 s.
    # r1, 0.5 m to go: "now" counts r0 as at the point now, t = max(0.5, 0 + 0.8) = 0.8 s;
    # "pass" as 0.4 s ago, t = max(0.5, -0.4 + 0.8) = 0.5 s, its own time
    conflict, fleet = make([0, 1], s=[-0.4, 0.5], vmax=[1.0, 1.0])
    assert headway(conflict, fleet, 1, 0.3) == pytest.approx(0.5 / 0.8)
    assert headway(conflict, fleet, 1, 0.3, headway_from="now") == pytest.approx(0.5 / 0.8)
    assert headway(conflict, fleet, 1, 0.3, headway_from="pass") == pytest.approx(1.0)
    # r1 0.2 m from the point: t = max(0.2, 0.4) = 0.4 s
    conflict, fleet = make([0, 1], s=[-0.4, 0.2], vmax=[1.0, 1.0])
    assert headway(conflict, fleet, 1, 0.3, headway_from="pass") == pytest.approx(0.2 / 0.4)
    # the chain goes on from there: r2 0.9 m out, t = max(0.9, 0.4 + 0.8) = 1.2 s
    conflict, fleet = make([0, 1, 2], s=[-0.4, 0.2, 0.9], vmax=[1.0, 1.0, 1.0])
    assert headway(conflict, fleet, 2, 0.3, headway_from="pass") == pytest.approx(0.9 / 1.2)
    # a predecessor not yet at the point is scheduled as before, and a robot past it is never capped
    conflict, fleet = make([0, 1], s=[1.0, 1.2], vmax=[1.0, 1.0])
    assert headway(conflict, fleet, 1, 0.3, headway_from="pass") == pytest.approx(1.2 / 1.8)
    conflict, fleet = make([0, 1], s=[-0.4, -0.1], vmax=[1.0, 1.0])
    assert headway(conflict, fleet, 1, 0.3, headway_from="pass") == math.inf


def test_headway_from_reaches_gated_headway_and_by_zone_kind() -> None:
    # r1 inside the zone (committed) 0.5 m from the point, r0 0.4 m past it: the gate is not in the
    # way, and the cap is the headway's in both policies
    conflict, fleet = make([0, 1], s=[-0.4, 0.5], vmax=[1.0, 1.0])
    conflict = replace(conflict, distance=np.array([0.0, 0.0]), kind="passage")
    for policy in (gated_headway, by_zone_kind):
        assert policy(conflict, fleet, 1, 0.3) == pytest.approx(0.5 / 0.8)
        assert policy(conflict, fleet, 1, 0.3, headway_from="pass") == pytest.approx(1.0)
    # inverse-sigma ignores it
    plain = inverse_sigma(conflict, fleet, 1, 0.3)
    assert inverse_sigma(conflict, fleet, 1, 0.3, headway_from="pass") == plain


def test_headway_from_config() -> None:
    assert load_robot_config("f110").priority.headway_from == "pass"
    assert load_robot_config("jackal").priority.headway_from == "now"
    assert load_robot_config("spot").priority.headway_from == "now"
    with pytest.raises(ValidationError):
        PriorityConfig(headway_from="later")


# --------------------------------------------------------------------------- approach_gain


def test_approach_gain_caps_by_the_shortfall_from_arriving_at_full_speed() -> None:
    # r0 1.0 m out at 1 m/s: t_1 = 1.0 s; h = 0.3 + 0.5 = 0.8 s, so r1 (1.2 m out) is due at 1.8 s.
    # At full speed it would be there at 1.2 s: it is 1·1.8 − 1.2 = 0.6 m too close
    conflict, fleet = make([0, 1], s=[1.0, 1.2], vmax=[1.0, 1.0])
    assert headway(conflict, fleet, 1, 0.3) == pytest.approx(1.2 / 1.8)  # constant speed
    assert headway(conflict, fleet, 1, 0.3, approach_gain=0.0) == pytest.approx(1.2 / 1.8)
    assert headway(conflict, fleet, 1, 0.3, approach_gain=0.5) == pytest.approx(1.0 - 0.5 * 0.6)
    assert headway(conflict, fleet, 1, 0.3, approach_gain=2.0) == 0.0  # never below 0
    # the first robot, and one far enough back to arrive on time at full speed, are not capped
    assert headway(conflict, fleet, 0, 0.3, approach_gain=2.0) == math.inf
    conflict, fleet = make([0, 1], s=[1.0, 2.5], vmax=[1.0, 1.0])
    assert headway(conflict, fleet, 1, 0.3, approach_gain=2.0) == math.inf
    # it reaches gated-headway and by-zone-kind in a passage (r1 inside the zone: no gate);
    # inverse-sigma ignores it
    conflict, fleet = make([0, 1], s=[1.0, 1.2], vmax=[1.0, 1.0])
    conflict = replace(conflict, distance=np.array([0.0, 0.0]), kind="passage")
    for policy in (gated_headway, by_zone_kind):
        assert policy(conflict, fleet, 1, 0.3, approach_gain=0.5) == pytest.approx(0.7)
    assert inverse_sigma(conflict, fleet, 1, 0.3, approach_gain=0.5) == inverse_sigma(conflict, fleet, 1, 0.3)


def _arrival(approach_gain: float) -> tuple[float, float, float]:
    """A 1-D run: r0 drives at its full 1 m/s from 1.0 m out; r1 starts at rest 1.2 m out, obeys
    the headway cap (headway_s 0.3, h = 0.8 s, headway_from "pass") and accelerates at up to
    4 m/s². Returns r1's arrival time, its scheduled time and its speed when it reaches the point."""
    dt, accel = 0.005, 4.0
    s0, s1, v1, t = 1.0, 1.2, 0.0, 0.0
    due = 1.0 + 0.8
    while s1 > 0.0 and t < 10.0:
        conflict, fleet = make([0, 1], s=[s0, s1], vmax=[1.0, 1.0])
        cap = headway(conflict, fleet, 1, 0.3, headway_from="pass", approach_gain=approach_gain)
        cap = min(cap, 1.0)
        v1 = min(cap, v1 + accel * dt)
        s0, s1, t = s0 - dt, s1 - v1 * dt, t + dt
    return t, due, v1


def test_approach_gain_arrives_on_time_at_full_speed_where_constant_speed_crawls() -> None:
    t_const, due, v_const = _arrival(0.0)
    t_gain, _, v_gain = _arrival(4.0)
    # neither reaches the point before its time (one step of slack for the integration), and both
    # reach it
    assert due - 0.01 <= t_const < 10.0 and due - 0.01 <= t_gain < 10.0
    # the constant-speed law arrives at about s/t = 1.2/1.8 of full speed; the gain at full speed,
    # and no later than 0.1 s after its time
    assert v_const < 0.75
    assert v_gain > 0.95
    assert t_gain <= due + 0.1


def test_approach_gain_and_path_headway_config() -> None:
    for kind in ("f110", "f110-vesc"):
        assert load_robot_config(kind).priority.approach_gain == 4.0
        assert load_robot_config(kind).priority.path_headway_s == 0.2
    for kind in ("jackal", "spot"):
        assert load_robot_config(kind).priority.approach_gain == 0.0
        assert load_robot_config(kind).priority.path_headway_s is None
    with pytest.raises(ValidationError):
        PriorityConfig(approach_gain=-1.0)
    with pytest.raises(ValidationError):
        PriorityConfig(path_headway_s=-0.1)


# --------------------------------------------------------------------------- gate_release "predicted"


def _crossing(pred_speed: float, pred_distance: float, pred_heading: float = 0.8) -> tuple[Conflict, Fleet]:
    # r0 first, 0.3 m short of the conflict point, heading across r1's way (0.8 rad: crossing,
    # neither following nor head-on); r1 second, 1.2 m short, 0.9 m outside the zone
    conflict, fleet = make([0, 1], s=[0.3, 1.2], vmax=[1.5, 1.5])
    fleet = replace(
        fleet, heading=np.array([pred_heading, 0.0]), speed=np.array([pred_speed, 0.0])
    )
    return replace(conflict, distance=np.array([pred_distance, 0.9]), kind="passage"), fleet


def test_gate_release_predicted_lets_a_follower_go_once_the_one_ahead_will_pass_first() -> None:
    stop_line = math.sqrt(2.0 * 1.0 * (0.9 - 0.15))  # braking to 0.15 m short of the zone edge
    conflict, fleet = _crossing(1.0, 0.0)  # inside the zone at 1 m/s: at the point in 0.3 s
    free = headway(conflict, fleet, 1, 0.3)
    assert free > stop_line
    assert gated_headway(conflict, fleet, 1, 0.3) == pytest.approx(stop_line)  # "passed": held
    assert gated_headway(conflict, fleet, 1, 0.3, gate_release="predicted") == pytest.approx(free)
    # r1 could reach the point in 1.2 / 1.5 = 0.8 s: r0 at 0.4 m/s takes 0.75 s
    slow, fleet_slow = _crossing(0.4, 0.0)
    assert gated_headway(slow, fleet_slow, 1, 0.3, gate_release="predicted") > stop_line
    slower, fleet_slower = _crossing(0.35, 0.0)  # 0.86 s: r1 could be there first
    assert gated_headway(slower, fleet_slower, 1, 0.3, gate_release="predicted") == pytest.approx(stop_line)
    # not while r0 is outside the zone, nearly still (under RELEASE_SPEED 0.3 m/s), or head-on
    for c, f in (_crossing(1.0, 0.1), _crossing(0.25, 0.0), _crossing(1.0, 0.0, math.pi)):
        assert gated_headway(c, f, 1, 0.3, gate_release="predicted") == pytest.approx(
            gated_headway(c, f, 1, 0.3)
        )
        assert gated_headway(c, f, 1, 0.3) <= stop_line + 1e-9
    # by-zone-kind passes it on in a passage
    assert by_zone_kind(conflict, fleet, 1, 0.3, gate_release="predicted") == pytest.approx(free)


def test_gate_release_config() -> None:
    # "predicted" is the F1/10's (on a searched path, see below); the Jackal and the Spot wait
    # for the point to be passed, as does a config that does not say
    for kind in ("f110", "f110-vesc"):
        assert load_robot_config(kind).priority.gate_release == "predicted"
    for kind in ("jackal", "spot"):
        assert load_robot_config(kind).priority.gate_release == "passed"
    assert PriorityConfig().gate_release == "passed"
    with pytest.raises(ValidationError):
        PriorityConfig(gate_release="early")


def test_a_car_is_let_in_early_only_along_a_searched_path(monkeypatch: pytest.MonkeyPatch) -> None:
    # the mixed doorway 3, trial 5, with the F1/10 on "predicted" everywhere: in the 1 m door the
    # car steered by the arcs, went in at full speed behind the Jackal and wedged at the wall
    # beside the door. Without a searched path, "predicted" is "passed". The same goes for the
    # approach gain and the path headway: with the F1/10's 0.2 s headway on the arcs too, the
    # mixed doorway 6 fell from 24/25 to 23/25 (trials 4 and 8: a car stuck at the door)
    got: list[tuple[str, float, float]] = []
    real = prio.get_speed_policy

    def spy(name: str) -> Callable[..., float]:
        fn = real(name)

        def recorded(
            conflict: Conflict, fleet: Fleet, me: int, headway_s: float, **options: str | float
        ) -> float:
            got.append((options["gate_release"], options["approach_gain"], headway_s))
            return fn(conflict, fleet, me, headway_s, **options)

        return recorded

    monkeypatch.setattr(prio, "get_speed_policy", spy)
    spec = RobotSpec("r0", load_robot_config("f110"))
    pcfg = spec.config.priority
    assert (pcfg.approach_gain, pcfg.path_headway_s, pcfg.headway_s) == (4.0, 0.2, 0.3)
    own = RobotState("r0", Pose(-1.6, 0.0, 0.0), Twist(), spec.footprint, spec.limits.max_speed, stamp=0.0)
    other = RobotState("r1", Pose(-1.3, 0.9, -0.6), Twist(), spec.footprint, spec.limits.max_speed, stamp=0.0)
    obs = Observation(0.0, own, (other,), (1.2, 0.0), spec, _world("doorway-lab"), 0.025)
    _, mem = decide(obs, Memory())  # searches its path to the goal, through the gap
    assert mem.car.path is not None
    got.clear()
    prio.snupi_priority(obs, mem)
    assert got == [("predicted", 4.0, 0.2)]
    got.clear()
    prio.snupi_priority(obs, replace(mem, car=replace(mem.car, path=None)))
    assert got == [("passed", 0.0, 0.3)]
    # a config without a path headway keeps headway_s on the path too
    plain = RobotSpec("r0", load_robot_config("f110", overrides=["priority.path_headway_s=null"]))
    obs = replace(obs, spec=plain, own=replace(own, footprint=plain.footprint))
    got.clear()
    prio.snupi_priority(obs, mem)
    assert got == [("predicted", 4.0, 0.3)]


# --------------------------------------------------------------------------- by-zone-kind


def test_by_zone_kind_gates_in_a_passage_and_slows_by_sigma_at_a_junction() -> None:
    # r1 second in turn, 1.2 m short of a zone it has not entered, r0 a metre ahead and not yet through:
    # gated-headway holds r1 at the stop line (cap well below V_MAX/2), inverse-sigma lets it roll at
    # V_MAX/2, and by-zone-kind does the one or the other by the zone's kind
    conflict, fleet = make([0, 1], s=[1.0, 2.0], vmax=[2.0, 2.0])
    conflict = replace(conflict, distance=np.array([0.0, 1.2]))
    gated = gated_headway(conflict, fleet, 1, 0.3)
    assert gated == pytest.approx(math.sqrt(2.0 * 1.0 * (1.2 - 0.15)))
    assert gated != pytest.approx(1.0)
    passage = replace(conflict, kind="passage")
    junction = replace(conflict, kind="junction")
    assert by_zone_kind(passage, fleet, 1, 0.3) == gated
    assert by_zone_kind(junction, fleet, 1, 0.3) == inverse_sigma(junction, fleet, 1, 0.3) == 1.0
    # a kind the table does not name is treated like a passage
    assert by_zone_kind(replace(conflict, kind="roundabout"), fleet, 1, 0.3) == gated
    assert get_speed_policy("by-zone-kind") is by_zone_kind
    assert set(ZONE_KIND_POLICY.values()) <= set(SPEED_POLICIES)


def test_bundled_zone_kinds() -> None:
    from agentd.sim.scenario import load_scenario

    kinds = {name: {z.kind for z in load_scenario(name).zones} for name in ("doorway", "intersection")}
    assert kinds == {"doorway": {"passage"}, "intersection": {"junction"}}


# --------------------------------------------------------------------------- registry and config


def test_unknown_policy_lists_the_known_ones() -> None:
    with pytest.raises(ValueError) as err:
        get_speed_policy("warp-drive")
    msg = str(err.value)
    assert "warp-drive" in msg
    for name in ("headway", "inverse-sigma"):
        assert name in msg
    assert set(SPEED_POLICIES) >= {"headway", "inverse-sigma"}


def test_config_rejects_unknown_speed_policy() -> None:
    with pytest.raises(ConfigError) as err:
        load_robot_config("jackal", ["priority.speed_policy=warp-drive"])
    msg = str(err.value)
    # names the file, the section and key, the bad value and the known policies
    assert "jackal.yaml" in msg and "priority" in msg and "speed_policy" in msg and "warp-drive" in msg
    assert "headway" in msg and "inverse-sigma" in msg
    with pytest.raises(ValidationError):
        PriorityConfig(speed_policy="warp-drive")


@pytest.mark.parametrize("name", ["headway", "inverse-sigma"])
def test_config_accepts_known_speed_policies(name: str) -> None:
    cfg = load_robot_config("jackal", [f"priority.speed_policy={name}"])
    assert cfg.priority.speed_policy == name
    assert get_speed_policy(cfg.priority.speed_policy) is SPEED_POLICIES[name]


def test_default_policy_is_registered() -> None:
    assert PriorityConfig().speed_policy in SPEED_POLICIES


def test_registered_policy_becomes_valid_in_config() -> None:
    name = "test-constant-cap"
    assert name not in SPEED_POLICIES
    with pytest.raises(ValidationError):
        PriorityConfig(speed_policy=name)
    try:

        @speed_policy(name)
        def constant(conflict: Conflict, fleet: Fleet, me: int, headway_s: float) -> float:
            return 0.25

        assert PriorityConfig(speed_policy=name).speed_policy == name
        conflict, fleet = make([0, 1], s=[1.0, 1.0], vmax=[1.0, 1.0])
        assert get_speed_policy(name)(conflict, fleet, 1, 0.3) == 0.25
        # registered in the plain four-argument form: called as snupi_priority calls every policy
        assert get_speed_policy(name)(conflict, fleet, 1, 0.3, headway_from="pass") == 0.25
        assert (
            get_speed_policy(name)(conflict, fleet, 1, 0.3, headway_from="pass", gate_release="predicted")
            == 0.25
        )
        # one that takes some of the options gets those and no others
        seen: list[dict[str, str]] = []

        @speed_policy(name)
        def picky(conflict: Conflict, fleet: Fleet, me: int, headway_s: float, *, gate_release: str) -> float:
            seen.append({"gate_release": gate_release})
            return 0.5

        policy = get_speed_policy(name)
        assert policy(conflict, fleet, 1, 0.3, headway_from="pass", gate_release="predicted") == 0.5
        assert seen == [{"gate_release": "predicted"}]
    finally:
        SPEED_POLICIES.pop(name, None)


def test_gate_release_reaches_the_cars_through_their_config() -> None:
    # the config key gets from the robot config through snupi_priority to the gate: lab doorway,
    # seed 1, trial 5, the same cars crossing in the same order, the followers sooner (1.31 /
    # 2.22 / 3.02 s with "passed", 1.31 / 2.03 / 2.74 s with "predicted")
    times = {}
    for release in ("passed", "predicted"):
        spec = RunSpec("doorway-lab", 3, trials=25, seed=1, overrides=(f"priority.gate_release={release}",))
        m, rec = run_trial(spec, 5, keep_record=True)
        assert m["success"] == 1.0 and m["collisions"] == 0.0
        times[release] = np.sort(gap_crossing_times(rec))
    assert times["predicted"][0] == pytest.approx(times["passed"][0], abs=0.05)
    assert times["predicted"][2] < times["passed"][2] - 0.2
