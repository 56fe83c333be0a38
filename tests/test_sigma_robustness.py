"""σ under noisy, late observations: what keeps every robot on the same order.

The pieces (agentd.priority.conflict / sigma / policy): states brought to a common reference time,
a filter over each robot's observations, membership exit hysteresis, ties between bids closer than
the noise broken by robot id, queues that stay queues, "past the conflict point" only in the zone;
and, end to end, the agreement of a short simulated episode under the faulty sensing model.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import agentd.priority.conflict as C
from agentd.core.geometry import advance_pose
from agentd.core.types import Footprint, Pose, RobotState, Twist
from agentd.priority.conflict import EXIT_DIST, Fleet, progress_to_point, smooth, zone_view
from agentd.priority.sigma import TIE_ENTER_S, conflict_order
from agentd.world import ConflictZone

FP = Footprint(0.5, 0.43)
DETECT = 3.0
TOL = math.radians(75.0)
ZONE = ConflictZone("door", np.array([[4.0, 4.0], [6.0, 4.0], [6.0, 6.0], [4.0, 6.0]]), "junction")
EAST, NORTH, WEST, SOUTH = 0.0, math.pi / 2, math.pi, -math.pi / 2


def rs(
    rid: str,
    x: float,
    y: float,
    theta: float,
    v: float = 0.0,
    vmax: float = 1.0,
    stamp: float = 0.0,
    w: float = 0.0,
) -> RobotState:
    return RobotState(rid, Pose(x, y, theta), Twist(v, 0.0, w), FP, vmax, stamp=stamp)


def order(states: list[RobotState], **kw) -> tuple[str, ...] | None:
    fleet = Fleet.of(states)
    c = conflict_order(ZONE, fleet, DETECT, TOL, **kw)
    return None if c is None else tuple(fleet.ids[i] for i in c.order)


# --------------------------------------------------------------------------- reference time


def test_fleet_at_extrapolates_to_the_reference_time() -> None:
    old = rs("a", 1.0, 2.0, EAST, v=2.0, stamp=0.9)  # 100 ms late
    fresh = rs("b", 1.0, 3.0, NORTH, v=1.0, stamp=1.0)
    f = Fleet.at([old, fresh], 1.0)
    np.testing.assert_allclose(f.xy, [[1.2, 2.0], [1.0, 3.0]], atol=1e-12)
    # with a forward acceleration the extrapolation and the speed follow it (braking stops at 0)
    f = Fleet.at([old], 1.0, accel=[-4.0])
    np.testing.assert_allclose(f.xy[0], [1.0 + 0.1 * (2.0 + 1.6) / 2, 2.0], atol=1e-12)
    np.testing.assert_allclose(f.speed, [1.6])
    assert Fleet.at([rs("c", 0.0, 0.0, EAST, v=0.2, stamp=0.9)], 1.0, accel=[-8.0]).speed[0] == 0.0
    # stale or very old observations are taken as they are
    very_old = rs("d", 1.0, 2.0, EAST, v=2.0, stamp=0.0)
    np.testing.assert_allclose(Fleet.at([very_old], 1.0).xy, [[1.0, 2.0]])


def test_fleet_at_turns_along_the_yaw_rate() -> None:
    st = rs("a", 0.0, 0.0, EAST, v=1.0, stamp=0.0, w=1.0)
    f = Fleet.at([st], 0.2)
    assert f.heading[0] == pytest.approx(0.2)
    assert f.xy[0, 1] > 0.0  # it turned left


# --------------------------------------------------------------------------- filter


def test_smooth_shrinks_independent_noise_and_two_observers_converge() -> None:
    rng = np.random.default_rng(3)
    tracks_a: dict = {}
    tracks_b: dict = {}
    est_a = est_b = None
    for k in range(200):
        t = k * 0.025
        obs_a = rs(
            "x", 2.0 + rng.normal(0, 0.02), 1.0 + rng.normal(0, 0.02), EAST + rng.normal(0, 0.02), stamp=t
        )
        obs_b = rs(
            "x", 2.0 + rng.normal(0, 0.02), 1.0 + rng.normal(0, 0.02), EAST + rng.normal(0, 0.02), stamp=t
        )
        tracks_a, (est_a,) = smooth(tracks_a, [obs_a])
        tracks_b, (est_b,) = smooth(tracks_b, [obs_b])
    assert est_a is not None and est_b is not None
    # raw observers differ by ~2.8 cm (std of a difference of two 2 cm noises); filtered well below 1 cm
    assert math.hypot(est_a.pose.x - est_b.pose.x, est_a.pose.y - est_b.pose.y) < 0.01
    assert math.hypot(est_a.pose.x - 2.0, est_a.pose.y - 1.0) < 0.01


def test_smooth_follows_motion_explained_by_the_twist_and_repeats_are_ignored() -> None:
    tracks: dict = {}
    est = None
    for k in range(80):
        t = k * 0.025
        tracks, (est,) = smooth(tracks, [rs("x", 1.5 * t, 0.0, EAST, v=1.5, stamp=t)])
    assert est is not None and est.pose.x == pytest.approx(1.5 * 79 * 0.025, abs=1e-9)
    # a dropped message repeats the last observation: the track does not move
    again, (same,) = smooth(tracks, [rs("x", 5.0, 0.0, EAST, v=1.5, stamp=79 * 0.025)])
    assert again["x"] == tracks["x"] and same.pose.x == pytest.approx(est.pose.x)
    # a jump the twist does not explain restarts the track at the observation
    _, (jumped,) = smooth(tracks, [rs("x", 9.0, 3.0, EAST, v=1.5, stamp=80 * 0.025)])
    assert (jumped.pose.x, jumped.pose.y) == (9.0, 3.0)


def _two_observers(noise: float, steps: int = 400) -> tuple[np.ndarray, list]:
    """Two observers filter their own noisy copies of a robot driving a curve that speeds up and
    slows down; returns their estimates' distance apart (m) at every step and one track."""
    rng = np.random.default_rng(5)
    ta: dict = {}
    tb: dict = {}
    gaps = []
    x = y = th = 0.0
    v_prev = w_prev = 0.0
    for k in range(steps):
        t = k * 0.025
        v, w = 1.0 + 0.8 * math.sin(0.7 * t), 0.6 * math.cos(0.3 * t)
        if k:
            x, y, th = advance_pose(x, y, th, 0.5 * (v + v_prev), 0.0, 0.5 * (w + w_prev), 0.025)
        v_prev, w_prev = v, w
        obs = []
        for _ in range(2):
            nx, ny = rng.normal(0.0, noise, 2) if noise else (0.0, 0.0)
            obs.append(rs("x", x + nx, y + ny, th, v=v, w=w, stamp=t))
        ta, (ea,) = smooth(ta, [obs[0]])
        tb, (eb,) = smooth(tb, [obs[1]])
        gaps.append(math.hypot(ea.pose.x - eb.pose.x, ea.pose.y - eb.pose.y))
    return np.array(gaps), ta["x"]


def test_smooth_lowers_its_gain_for_noisy_measurements_only(monkeypatch: pytest.MonkeyPatch) -> None:
    """The gain adapts to the measurements' scatter: exact observations of a robot that turns and
    changes speed scatter by about a millimetre and keep the fixed gain (the filter is the same as
    before); under 2 cm noise the gain falls to SMOOTH_GAIN_MIN, and two observers' estimates
    lie much closer together than with the fixed gain."""
    _, track = _two_observers(0.0)
    assert track.scatter < C.SMOOTH_SCATTER_M**2
    adaptive, track = _two_observers(0.02)
    assert track.scatter > C.SMOOTH_SCATTER_M**2
    monkeypatch.setattr(C, "SMOOTH_GAIN_MIN", C.SMOOTH_GAIN)  # the fixed-gain filter
    fixed, _ = _two_observers(0.02)
    late = slice(200, None)  # once the running mean of the first observations is over
    rms_a = float(np.sqrt(np.mean(adaptive[late] ** 2)))
    rms_f = float(np.sqrt(np.mean(fixed[late] ** 2)))
    assert rms_a < 0.6 * rms_f, (rms_a, rms_f)


def _published_and_peers(own_noise: float, peer_noise: float, steps: int = 200) -> tuple[dict, dict]:
    """Robot "a" filters its own published states (with ``own_noise`` in them) and its tracks of
    two peers (with ``peer_noise``); robot "b" filters a's states as received (a's published ones,
    plus ``peer_noise - own_noise`` more of its own noise when that is positive: observer noise).
    Returns a's and b's tracks."""
    rng = np.random.default_rng(11)
    ta: dict = {}
    tb: dict = {}
    extra = max(peer_noise - own_noise, 0.0)
    for k in range(steps):
        t = k * 0.025
        mine = rs("a", 1.0 * t + rng.normal(0, own_noise), rng.normal(0, own_noise), EAST, v=1.0, stamp=t)
        nx, ny = rng.normal(0, extra, 2)
        seen = rs("a", mine.pose.x + nx, mine.pose.y + ny, EAST, v=1.0, stamp=t)
        peers = [
            rs(rid, 5.0 + rng.normal(0, peer_noise), y0 + rng.normal(0, peer_noise), EAST, stamp=t)
            for rid, y0 in (("p", 2.0), ("q", -2.0))
        ]
        ta, _ = smooth(ta, [mine, *peers], own="a")
        tb, _ = smooth(tb, [seen, *peers], own="b")
    return ta, tb


def test_a_robot_filters_itself_with_the_gain_the_others_use(monkeypatch: pytest.MonkeyPatch) -> None:
    """Gossip (its localization's noise is in what everyone receives): its own scatter is the
    others' scatter of it, it filters itself with its own gain, and its track of itself equals
    theirs exactly. Observer noise (it measures itself exactly, the others through 2 cm noise): it
    filters itself with its peers' gain, the one the others need for it (SMOOTH_GAIN_MIN here;
    1 mm stands for its own exact measurement, which a filter at any gain follows exactly)."""
    # 6 mm: scatter about 1 cm, where the gain (about 0.02) is not yet at its floor and differs
    # from robot to robot with the scatter each track measured
    ta, tb = _published_and_peers(own_noise=0.006, peer_noise=0.006)
    assert ta["a"] == tb["a"]
    assert ta["a"].scatter > C.SMOOTH_SCATTER_M**2
    assert C._noise_gain(ta["a"].scatter, C.SMOOTH_GAIN) > C.SMOOTH_GAIN_MIN
    ta, _ = _published_and_peers(own_noise=0.001, peer_noise=0.02)
    assert ta["a"].scatter < C.OWN_CLEAN * ta["p"].scatter  # it looks clean to itself
    assert C._noise_gain(ta["p"].scatter, C.SMOOTH_GAIN) == pytest.approx(C.SMOOTH_GAIN_MIN)
    monkeypatch.setattr(C, "OWN_CLEAN", 0.0)  # never the peers' gain
    ta_own, _ = _published_and_peers(own_noise=0.001, peer_noise=0.02)
    assert ta_own["a"] != ta["a"]  # so above it did filter itself with its peers' gain


def test_smooth_is_deterministic_on_identical_inputs() -> None:
    seq = [rs("x", 0.1 * k + 0.01 * (-1) ** k, 0.0, EAST, v=4.0, stamp=0.025 * k) for k in range(30)]
    ta: dict = {}
    tb: dict = {}
    for st in seq:
        ta, _ = smooth(ta, [st])
        tb, _ = smooth(tb, [st])
    assert ta == tb


# --------------------------------------------------------------------------- membership


def test_member_exits_only_clearly() -> None:
    # 0.1 m beyond detect_dist, facing the zone: not a newcomer, but a member stays in
    st = rs("a", 4.0 - DETECT - 0.1, 5.0, EAST)
    fleet = Fleet.of([st])
    assert not zone_view(ZONE, fleet, DETECT, TOL).member[0]
    assert zone_view(ZONE, fleet, DETECT, TOL, np.array([True])).member[0]
    # beyond the exit band it leaves
    far = Fleet.of([rs("a", 4.0 - DETECT - EXIT_DIST - 0.05, 5.0, EAST)])
    assert not zone_view(ZONE, far, DETECT, TOL, np.array([True])).member[0]
    # a robot leaving the zone heading away leaves, hysteresis or not
    out = Fleet.of([rs("a", 6.2, 5.0, EAST)])
    assert not zone_view(ZONE, out, DETECT, TOL, np.array([True])).member[0]
    # just out of the zone it is still in (EXIT_INSIDE), whatever the heading
    edge = Fleet.of([rs("a", 6.05, 5.0, EAST)])
    assert zone_view(ZONE, edge, DETECT, TOL, np.array([True])).member[0]
    assert order([rs("a", 6.05, 5.0, EAST)], prev_members=("a",)) == ("a",)


# --------------------------------------------------------------------------- order


@pytest.mark.parametrize("eps", [-0.03, -0.01, 0.0, 0.01, 0.03])
def test_near_equal_bids_are_ordered_by_id_not_by_noise(eps: float) -> None:
    # waiting at two stop lines of a junction, about equally far from the zone (within the noise)
    west = rs("r2", 4.0 - 0.5 - eps, 5.0, EAST)
    south = rs("r1", 5.0, 4.0 - 0.5, NORTH)
    assert abs(eps) < TIE_ENTER_S  # vmax 1 m/s: eps metres are eps seconds
    assert order([west, south]) == ("r1", "r2")
    assert order([south, west]) == ("r1", "r2")


def test_clearly_different_bids_go_by_the_bid() -> None:
    west = rs("r2", 4.0 - 0.5, 5.0, EAST)
    south = rs("r1", 5.0, 4.0 - 0.5 - 2 * TIE_ENTER_S - 0.05, NORTH)
    assert order([west, south]) == ("r2", "r1")


def test_a_robot_never_goes_before_the_one_ahead_of_it_in_its_lane() -> None:
    # "b" is behind "a" on the same line, but so much faster that its bid (time to the zone) is higher
    a = rs("a", 3.2, 5.0, EAST, vmax=0.5)  # 0.8 m: 1.6 s
    b = rs("b", 2.4, 5.0, EAST, vmax=2.0)  # 1.6 m: 0.8 s
    assert order([a, b]) == ("a", "b")
    # side by side (not in one lane) the bid decides
    b_side = rs("b", 2.4, 3.5, EAST + 0.3, vmax=2.0)
    assert order([a, b_side]) == ("b", "a")


def test_turning_in_place_outside_the_zone_does_not_pass_the_point() -> None:
    fleet = Fleet.of([rs("a", 2.0, 5.0, SOUTH), rs("b", 5.0, 5.5, NORTH)])
    view = zone_view(ZONE, fleet, DETECT, TOL)
    s = progress_to_point(fleet, ZONE.centroid, view.inside)
    assert s[0] == pytest.approx(3.0)  # outside: before the point whatever the heading
    assert s[1] == pytest.approx(-0.5)  # inside, the centroid behind it: past it
    # facing away while waiting near the zone it keeps its place behind a robot facing the zone
    a = rs("a", 3.5, 5.0, EAST + math.radians(70))  # member (within 75°), 0.5 m from the zone
    b = rs("b", 5.0, 3.0, NORTH)  # 1 m from the zone
    assert order([a, b]) == ("a", "b")


# --------------------------------------------------------------------------- end to end


def test_faulty_sensing_agreement_in_a_short_doorway_episode() -> None:
    from agentd.sim.runner import RunSpec, run_trial

    m, _ = run_trial(RunSpec("doorway", 3, 1, 1, sensing="faulty"), 0)
    assert m["success"] == 1.0
    assert m["sigma_agreement"] is not None and m["sigma_agreement"] >= 0.97


def test_the_named_sensing_models() -> None:
    from agentd.sim.simulator import SensingModel

    noisy = SensingModel.named("noisy")  # the condition: 2 cm noise, 100 ms latency
    assert (noisy.latency_steps, noisy.noise_pos) == (4, 0.02)
    assert (noisy.noise_theta, noisy.noise_vel, noisy.drop_prob) == (0.0, 0.0, 0.0)
    faulty = SensingModel.named("faulty")  # that and more
    assert (faulty.latency_steps, faulty.noise_pos) == (4, 0.02)
    assert faulty.noise_theta > 0 and faulty.noise_vel > 0 and faulty.drop_prob > 0
    assert not SensingModel.named("default").noisy and noisy.noisy
    loc, jit = SensingModel.named("localization"), SensingModel.named("jitter")
    assert (loc.noise_at, loc.jitter_steps, jit.noise_at, jit.jitter_steps) == ("robot", 0, "robot", 2)
    assert noisy.noise_at == "observer" and (loc.latency_steps, loc.noise_pos) == (4, 0.02)
    with pytest.raises(ValueError, match="known: default, noisy, localization, jitter, faulty"):
        SensingModel.named("lossy")


def test_the_position_noise_of_a_named_model_can_be_set() -> None:
    """``--noise-pos``: only the position noise changes, only where there is some, within 0-1 m."""
    from agentd.sim.runner import RunSpec
    from agentd.sim.simulator import SensingModel

    noisy = SensingModel.named("noisy")
    half = noisy.with_noise_pos(0.01)
    assert half.noise_pos == 0.01 and half.latency_steps == noisy.latency_steps
    assert half.noise_at == noisy.noise_at and half.noise_theta == noisy.noise_theta
    assert SensingModel.named("localization").with_noise_pos(0.005).noise_tau > 0.0
    assert not noisy.with_noise_pos(0.0).noisy  # latency only
    with pytest.raises(ValueError, match="needs a sensing model with position noise"):
        SensingModel.named("default").with_noise_pos(0.01)
    for bad in (-0.01, 1.5, math.nan, math.inf):
        with pytest.raises(ValueError, match="between 0 and 1 m"):
            noisy.with_noise_pos(bad)
    with pytest.raises(ValueError, match="needs a sensing model"):
        RunSpec("doorway", 3, sensing="default", noise_pos=0.01)


def test_the_position_noise_reaches_the_simulator() -> None:
    """2 cm set explicitly is the noisy model itself, draw for draw; no noise is another run."""
    from agentd.sim.runner import RunSpec, run_trial

    def metrics(noise_pos: float | None) -> dict:
        m, _ = run_trial(RunSpec("doorway", 3, 1, 1, sensing="noisy", noise_pos=noise_pos), 0)
        return {k: v for k, v in m.items() if not k.startswith(("cycle_ms", "_"))}

    plain = metrics(None)
    assert metrics(0.02) == plain
    assert metrics(0.0)["delta_v"] != plain["delta_v"]


def test_own_state_is_judged_as_old_as_the_others_see_it() -> None:
    """Under a network latency of several cycles, a robot ranks its own published state of about
    that age (what the others have of it), not its fresher last one; one cycle late it is the last."""
    from agentd.agent import Observation, RobotSpec
    from agentd.core.config import load_robot_config
    from agentd.core.types import Pose, RobotState, Twist
    from agentd.priority.align import common_stamp, reference_delay
    from agentd.priority.policy import _own_as_seen

    spec = RobotSpec("a", load_robot_config("jackal"))
    dt = 0.025
    published = tuple(
        RobotState("a", Pose(0.1 * k, 0.0, 0.0), Twist(1.0, 0.0, 0.0), spec.footprint, 2.0, stamp=k * dt)
        for k in range(10)
    )
    t = 10 * dt

    def obs_with_age(age: float) -> Observation:
        other = RobotState("b", Pose(5.0, 0.0, 0.0), Twist(), spec.footprint, 2.0, stamp=t - age)
        return Observation(t, published[-1], (other,), (9.0, 0.0), spec, None, dt)  # type: ignore[arg-type]

    def own_at(age: float) -> RobotState:
        obs = obs_with_age(age)
        ages = [obs.t - o.stamp for o in obs.others if 0.0 <= obs.t - o.stamp <= 0.5]
        delay, _ = reference_delay((), obs.t, ages)
        return _own_as_seen(published, common_stamp(obs.t, delay, None))

    assert own_at(dt) is published[-1]
    assert own_at(4 * dt) is published[-4]
    assert own_at(100.0) is published[-1]  # too old: not a latency
    between = own_at(3.5 * dt)  # robots not in step: interpolated, as it is for the others
    assert between.stamp == pytest.approx(t - 3.5 * dt) and between.pose.x == pytest.approx(0.1 * 6.5)


def test_a_robot_filters_its_own_first_states_as_the_others_receive_them() -> None:
    """Before its first publication a robot's state is stamped now, as the others first receive it
    (and receive again next cycle, one cycle late): its own track and the others' tracks of it then
    take the same samples. When it stamped its very first state one cycle back, its own track took
    one sample more, the two filters weighed the first motion differently, and two robots whose
    times to the zone differed by just the tie threshold fell on either side of it for 1.2 s
    (intersection 7, trial 22: σ agreement 0.898 under the default sensing)."""
    import agentd.sim.simulator as sim
    from agentd.sim.runner import RunSpec, run_trial

    tracks: dict[tuple[float, str], dict] = {}
    decide = sim.decide

    def spy(obs, memory):
        cmd, mem = decide(obs, memory)
        if obs.t <= 0.2 and mem.priority is not None:
            tracks[(round(obs.t, 6), obs.own.robot_id)] = dict(mem.priority.tracks)
        return cmd, mem

    sim.decide = spy
    try:
        m, _ = run_trial(RunSpec("intersection", 7, trials=25, seed=1), 22)
    finally:
        sim.decide = decide
    assert m["success"] == 1.0
    assert m["sigma_agreement"] == 1.0
    # every robot's own track equals every other robot's track of it, sample for sample
    compared = 0
    for (t, me), mine in tracks.items():
        for (t2, other), theirs in tracks.items():
            if t2 == t and other != me and me in theirs and me in mine:
                assert theirs[me][1:4] == pytest.approx(mine[me][1:4], abs=1e-12), (t, me, other)
                compared += 1
    assert compared > 0


def test_a_robot_that_backs_off_in_the_door_gives_up_its_turn_for_every_observer() -> None:
    """doorway 10, trial 24 (after the lateral-acceleration limit): r5, first in σ, backed off the
    upper jamb inside the zone and r6 went through the door ahead of it. r5 and r6 kept r5's old
    turn (committed, by hysteresis); r8, which started tracking the zone while r5 backed off, saw
    both commit at once and ranked r6 first: 1.2 s of disagreement, agreement 0.957 under the
    default sensing. A robot backing up is not committed, so every observer ranks it anew."""
    from agentd.sim.runner import RunSpec, run_trial

    m, _ = run_trial(RunSpec("doorway", 10, trials=25, seed=1), 24)
    assert m["success"] == 1.0
    assert m["sigma_agreement"] == 1.0


def test_a_robot_that_turns_back_towards_a_zone_it_passed_knows_the_committed_order() -> None:
    """intersection 10, trial 16 (by-zone-kind: inverse-sigma at the junction): r7 crossed early,
    drove 3.2 m past the zone's edge and, turning about near its goal, faced the junction again and
    rejoined its conflict. It had stopped following the zone beyond detect_dist + EXIT_DIST, so it
    ranked the committed robots afresh (r3 before r1 by progress), while those that had watched saw
    r1 commit first and r3 back off and re-commit behind it: agreement 0.922. A robot now follows
    every zone within its path-ahead reach, whether the zone is on its path or not."""
    from agentd.sim.runner import RunSpec, run_trial

    m, rec = run_trial(RunSpec("intersection", 10, trials=25, seed=1), 16, keep_record=True)
    assert m["success"] == 1.0
    assert m["sigma_agreement"] == 1.0
    # the case is exercised: r7 holds a σ view of the junction again after crossing it
    r7 = rec.robot_ids.index("r7")
    held = [t for t, views in enumerate(rec.sigma_views) if "junction" in views[r7]]
    gaps = np.flatnonzero(np.diff(held) > 1)
    assert gaps.size >= 1, "r7 never left and rejoined the junction's conflict"
    assert held[gaps[0] + 1] * rec.dt == pytest.approx(10.85, abs=0.5)


def _received(sensing_name: str, monkeypatch: pytest.MonkeyPatch) -> tuple[list, object]:
    """Run three robots across an open floor under a named sensing model and record, every step,
    what each robot had of itself and of the others (receiver → {robot id: state})."""
    from agentd.core.types import Pose
    from agentd.sim import simulator
    from agentd.sim.simulator import SensingModel, SimRobot, simulate
    from tests.test_agent_decide import OPEN, spec_of

    seen: list[dict[str, dict[str, object]]] = []
    real_decide = simulator.decide

    def recording(obs, memory):
        if not seen or obs.own.robot_id in seen[-1]:
            seen.append({})
        seen[-1][obs.own.robot_id] = {o.robot_id: o for o in (obs.own, *obs.others)}
        return real_decide(obs, memory)

    monkeypatch.setattr(simulator, "decide", recording)
    robots = [
        SimRobot(spec_of("snupi", "jackal", f"r{k}"), Pose(1.5, 1.0 + 1.5 * k, 0.0), (8.5, 1.0 + 1.5 * k))
        for k in range(3)
    ]
    sensing = SensingModel.named(sensing_name)
    rec = simulate(OPEN, robots, time_limit=1.5, sensing=sensing, seed=4)
    return seen, rec


def test_localization_noise_reaches_every_receiver_alike(monkeypatch: pytest.MonkeyPatch) -> None:
    """``localization``: a robot's noisy estimate of itself is what it plans with and what every
    other robot receives, 100 ms later; ``noisy``: every receiver draws its own noise."""
    seen, rec = _received("localization", monkeypatch)
    lat = 4  # 100 ms at the simulator's 25 ms period
    for t in range(lat + 1, len(seen)):
        for rid in ("r0", "r1", "r2"):
            copies = [seen[t][rx][rid] for rx in seen[t] if rx != rid]
            assert all(c == copies[0] for c in copies)  # the same message at every receiver
            own_then = seen[t - lat][rid][rid]
            assert copies[0].pose == own_then.pose and copies[0].stamp == pytest.approx(own_then.stamp)
    # and the estimate is noisy: the robot's own pose is not where the simulator has it
    k = 10
    err = [abs(seen[k][rid][rid].pose.y - rec.poses[k, i, 1]) for i, rid in enumerate(("r0", "r1", "r2"))]
    assert max(err) > 1e-3
    seen_n, rec_n = _received("noisy", monkeypatch)
    copies = [seen_n[10][rx]["r0"].pose for rx in ("r1", "r2")]
    assert copies[0] != copies[1]  # each observer's own noisy copy
    assert seen_n[10]["r0"]["r0"].pose.y == pytest.approx(rec_n.poses[10, 0, 1], abs=1e-12)  # itself exactly


def test_localization_error_wanders_instead_of_jumping(monkeypatch: pytest.MonkeyPatch) -> None:
    """``localization``: a robot's error (its believed pose minus the simulator's) has the 2 cm
    spread but changes by a few millimetres a cycle (time constant 1 s), not by 2.8 cm."""
    seen, rec = _received("localization", monkeypatch)
    err = np.array(
        [
            [seen[k][rid][rid].pose.x - rec.poses[k, i, 0] for i, rid in enumerate(("r0", "r1", "r2"))]
            for k in range(len(seen))
        ]
    )
    assert 0.003 < float(np.abs(err).max()) < 0.1
    step = np.diff(err, axis=0)
    assert float(np.sqrt(np.mean(step**2))) < 0.006  # white 2 cm noise: 0.028


def test_jitter_delays_every_message_on_its_own_and_delivers_each_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``jitter``: every message reaches every receiver 4 to 6 cycles late, drawn per message, so a
    later one can overtake it. ``others`` holds the newest received (never going back);
    ``arrived`` lists every message as it arrives, each exactly once, late ones included."""
    from agentd.sim import simulator

    arrivals: dict[tuple[str, str], list[tuple[float, float]]] = {}
    real_decide = simulator.decide

    def recording(obs, memory):
        for st in obs.arrived:
            arrivals.setdefault((obs.own.robot_id, st.robot_id), []).append((obs.t, st.stamp))
        return real_decide(obs, memory)

    monkeypatch.setattr(simulator, "decide", recording)
    seen, _ = _received("jitter", monkeypatch)  # _received wraps the recording decide
    dt = 0.025
    ages: set[int] = set()
    overtaken = 0
    for (rx, _tx), got in arrivals.items():
        stamps = [s for _, s in got]
        assert len(stamps) == len(set(stamps))  # each message once
        steps = sorted(round(s / dt) for s in stamps)
        last = round(seen[-1][rx][rx].stamp / dt)
        assert set(range(last - 6)) <= set(steps)  # every message at least 6 cycles old has come
        ages |= {round((t - s) / dt) for t, s in got if s > 0}
        overtaken += sum(b < a for a, b in itertools.pairwise(stamps))
    assert ages <= {4, 5, 6} and len(ages) == 3
    assert overtaken > 0  # messages do overtake each other
    for t in range(1, len(seen)):
        for rx in seen[t]:
            for tx, st in seen[t][rx].items():
                if tx != rx:
                    assert st.stamp >= seen[t - 1][rx][tx].stamp  # the newest never goes back


def test_sensing_model_rejects_bad_parameters() -> None:
    from agentd.sim.simulator import SensingModel

    with pytest.raises(ValueError, match="noise_at"):
        SensingModel(noise_at="satellite")
    with pytest.raises(ValueError, match="jitter_steps"):
        SensingModel(jitter_steps=-1)
    with pytest.raises(ValueError, match="noise_tau"):
        SensingModel(noise_pos=0.02, noise_tau=1.0)  # a wandering error is a robot's, not an observer's
