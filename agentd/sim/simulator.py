"""Lockstep simulator: every robot runs ``decide`` once per period ``dt`` on what it observes.

Each step, for every robot that has not stopped for good:

1. it observes itself (its own localization: exact, unless the sensing model puts the noise there)
   and the others through the sensing model
   (by default one cycle late, as over the network; options add Gaussian noise, more latency,
   latency jitter and dropped observations — a dropped observation leaves the last received one in
   place). The noise is drawn either by every **observer** on every state it receives (a
   perception model: no two robots see the same numbers) or by every **robot** on its own
   localization (what the daemon does: a robot plans with and gossips its own noisy estimate, and
   every receiver gets the same message);
2. it calls :func:`agentd.agent.decide` with its memory;
3. the command is limited and integrated by the robot's kinematic model (``agentd.sim.kinematics``).

Robots that arrived (within the success radius of their goal) stay on the map, parked and
visible. The episode ends when every robot has arrived, at the time limit, or in a deadlock
(every robot not yet arrived moved less than 0.25 m over the last 2.5 s). Everything random is
drawn from one seeded generator, so the same seed gives the same episode.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from agentd.agent import Memory, Observation, RobotSpec, WorldModel, decide
from agentd.core.types import Pose, RobotState, Twist
from agentd.sim.kinematics import KinematicState, step
from agentd.sim.record import EpisodeRecord

DT = 0.025
DEADLOCK_WINDOW_S = 2.5
DEADLOCK_MOTION_M = 0.25
#: Time constant (s) of the localization error of the ``localization`` and ``jitter`` models.
LOCALIZATION_TAU_S = 1.0
#: The named sensing models of :meth:`SensingModel.named` (``agentd run --sensing``).
SENSING_NAMES: tuple[str, ...] = ("default", "noisy", "localization", "jitter", "faulty")


@dataclass(frozen=True)
class SensingModel:
    """How a robot sees the others. ``latency_steps`` ≥ 1 (1 = one cycle late, the default);
    ``noise_pos`` (m) and ``noise_theta`` (rad) are Gaussian standard deviations on poses,
    ``noise_vel`` (m/s) on speeds; ``drop_prob`` ∈ [0, 1) drops an observation.

    ``noise_at``: ``"observer"`` — every observer draws its own noise on every state it receives
    (independent copies: the harshest case for agreeing on σ); ``"robot"`` — every robot's
    localization is noisy, once per cycle: it plans with and publishes that estimate, and every
    receiver gets the same (delayed) message, as over the daemon's gossip. ``noise_tau`` (s, with
    ``"robot"`` only): 0 draws the noise afresh every cycle; above, each robot's localization error
    wanders as an Ornstein–Uhlenbeck process with that time constant and the same standard
    deviations, as a localizer's does (it does not jump 2 cm between two 25 ms cycles).
    ``jitter_steps`` ≥ 0: every message reaches every receiver ``latency_steps`` plus a uniform
    0..``jitter_steps`` cycles late, drawn per message and receiver, so messages can overtake
    each other. The observation's ``others`` hold the newest state received of each robot (a late
    older one does not replace it); ``arrived`` lists every state that arrived that cycle."""

    latency_steps: int = 1
    noise_pos: float = 0.0
    noise_theta: float = 0.0
    noise_vel: float = 0.0
    drop_prob: float = 0.0
    noise_at: str = "observer"
    noise_tau: float = 0.0
    jitter_steps: int = 0

    @classmethod
    def named(cls, name: str, dt: float = DT) -> SensingModel:
        """``default``; ``noisy``: 2 cm position noise drawn by every observer and 100 ms latency,
        nothing else; ``localization``: a 2 cm error in every robot's own localization (what it
        plans with and gossips), wandering with a time constant of ``LOCALIZATION_TAU_S``, and
        100 ms latency; ``jitter``: that, and every message 0 to 2 cycles later still, drawn per
        message and receiver; or ``faulty``: ``noisy``, plus 0.02 rad heading and 0.02 m/s speed
        noise and 5 % dropped messages."""
        if name == "default":
            return cls()
        if name == "noisy":
            return cls(latency_steps=max(1, round(0.1 / dt)), noise_pos=0.02)
        if name in ("localization", "jitter"):
            return cls(
                latency_steps=max(1, round(0.1 / dt)),
                noise_pos=0.02,
                noise_at="robot",
                noise_tau=LOCALIZATION_TAU_S,
                jitter_steps=2 if name == "jitter" else 0,
            )
        if name == "faulty":
            return cls(
                latency_steps=max(1, round(0.1 / dt)),
                noise_pos=0.02,
                noise_theta=0.02,
                noise_vel=0.02,
                drop_prob=0.05,
            )
        raise ValueError(f"unknown sensing model {name!r}; known: {', '.join(SENSING_NAMES)}")

    def __post_init__(self) -> None:
        if self.noise_at not in ("observer", "robot"):
            raise ValueError(f"noise_at must be 'observer' or 'robot', not {self.noise_at!r}")
        if self.jitter_steps < 0:
            raise ValueError("jitter_steps must be ≥ 0")
        if self.noise_tau < 0 or (self.noise_tau > 0 and self.noise_at != "robot"):
            raise ValueError("noise_tau must be ≥ 0, and is for noise_at='robot' only")

    def with_noise_pos(self, noise_pos: float) -> SensingModel:
        """This model with the position noise's standard deviation set to ``noise_pos`` (m, finite,
        0 to 1), everything else as it is (``agentd run --noise-pos``: how σ agreement degrades
        with the noise). Only for a model with position noise: adding noise to one without would
        be a different model, not a stronger one."""
        if not (math.isfinite(noise_pos) and 0.0 <= noise_pos <= 1.0):
            raise ValueError(f"--noise-pos must be between 0 and 1 m, not {noise_pos!r}")
        if self.noise_pos <= 0.0:
            raise ValueError(
                "--noise-pos needs a sensing model with position noise "
                "(noisy, localization, jitter or faulty)"
            )
        return replace(self, noise_pos=float(noise_pos))

    @property
    def noisy(self) -> bool:
        return self.noise_pos > 0 or self.noise_theta > 0 or self.noise_vel > 0 or self.drop_prob > 0


@dataclass(frozen=True)
class SimRobot:
    """One robot of an episode: its spec, start pose (map frame) and goal (x, y)."""

    spec: RobotSpec
    start: Pose
    goal: tuple[float, float]


def _state(spec: RobotSpec, ks: KinematicState, t: float) -> RobotState:
    return RobotState(spec.robot_id, ks.pose, ks.twist, spec.footprint, spec.limits.max_speed, stamp=t)


def _perceive(s: RobotState, sensing: SensingModel, rng: np.random.Generator) -> RobotState:
    p = s.pose
    nx, ny, nt, nv = rng.normal(0.0, 1.0, 4)
    pose = Pose(
        p.x + nx * sensing.noise_pos, p.y + ny * sensing.noise_pos, p.theta + nt * sensing.noise_theta
    )
    tw = Twist(s.twist.vx + nv * sensing.noise_vel, s.twist.vy, s.twist.omega)
    return replace(s, pose=pose, twist=tw)


def _drift(
    err: np.ndarray | None, n: int, sensing: SensingModel, dt: float, rng: np.random.Generator
) -> np.ndarray:
    """One step of the ``n`` robots' localization errors (n, 4: x, y m, θ rad, v m/s) as
    Ornstein–Uhlenbeck processes of time constant ``noise_tau`` whose stationary standard
    deviations are the noise's; without a previous ``err``, drawn from that stationary spread."""
    scale = np.array([sensing.noise_pos, sensing.noise_pos, sensing.noise_theta, sensing.noise_vel])
    fresh = rng.normal(0.0, 1.0, (n, 4)) * scale
    if err is None:
        return fresh
    a = math.exp(-dt / sensing.noise_tau)
    return a * err + math.sqrt(1.0 - a * a) * fresh


def _offset(s: RobotState, ex: float, ey: float, eth: float, ev: float) -> RobotState:
    p = s.pose
    return replace(
        s,
        pose=Pose(p.x + ex, p.y + ey, p.theta + eth),
        twist=Twist(s.twist.vx + ev, s.twist.vy, s.twist.omega),
    )


def _deliver(
    queue: list[tuple[int, RobotState]],
    sent: RobotState,
    t_idx: int,
    held: list[RobotState | None],
    j: int,
    sensing: SensingModel,
    rng: np.random.Generator,
    at_robot: bool,
) -> list[RobotState]:
    """Jitter: send ``sent`` (robot ``j``'s state published this step) on its way, with its own
    delay, and deliver what has arrived by step ``t_idx``, in order of arrival. ``held[j]`` becomes
    the newest state received (a late older one does not replace it). Returns the states that
    arrived (dropped ones excluded), each with the observer's noise if it draws its own."""
    lag = 0 if t_idx == 0 else sensing.latency_steps + int(rng.integers(0, sensing.jitter_steps + 1))
    queue.append((t_idx + lag, sent))
    due = sorted((q for q in queue if q[0] <= t_idx), key=lambda q: (q[0], q[1].stamp))
    queue[:] = [q for q in queue if q[0] > t_idx]
    came: list[RobotState] = []
    for _, st in due:
        if held[j] is not None and sensing.drop_prob > 0 and rng.random() < sensing.drop_prob:
            continue
        got = _perceive(st, sensing, rng) if sensing.noisy and not at_robot else st
        came.append(got)
        if held[j] is None or got.stamp > held[j].stamp:
            held[j] = got
    return came


def simulate(
    world: WorldModel,
    robots: list[SimRobot],
    *,
    time_limit: float = 75.0,
    dt: float = DT,
    sensing: SensingModel | None = None,
    seed: int | np.random.SeedSequence = 0,
    success_radius: float = 0.5,
    gap_line: tuple[tuple[float, float], tuple[float, float]] | None = None,
    gap_width: float | None = None,
    record_timing: bool = True,
) -> EpisodeRecord:
    """Run one episode and return its record (see :class:`EpisodeRecord`)."""
    sensing = sensing or SensingModel()
    if sensing.latency_steps < 1:
        raise ValueError("latency_steps must be ≥ 1 (robots see each other at least one cycle late)")
    rng = np.random.default_rng(seed)
    n = len(robots)
    n_steps = math.ceil(time_limit / dt - 1e-9)
    ks = [KinematicState(r.start, Twist()) for r in robots]
    mem = [Memory() for _ in robots]
    goals = np.array([r.goal for r in robots], dtype=float).reshape(n, 2)
    poses = np.zeros((n_steps + 1, n, 3))
    speeds = np.zeros((n_steps + 1, n))
    decide_ms = np.full((n_steps, n), np.nan)
    sigma_views: list[list[dict]] = []
    poses[0] = [(k.pose.x, k.pose.y, k.pose.theta) for k in ks]
    # history of the published states (the true ones, or each robot's noisy localization of
    # itself, see SensingModel.noise_at) for latency; views[i][j] = what robot i last received of j
    at_robot = sensing.noise_at == "robot" and sensing.noisy
    keep = sensing.latency_steps + sensing.jitter_steps + 2

    drift: list[np.ndarray] = []  # with noise_tau: the robots' localization errors (see _drift)

    def publish(states: list[RobotState]) -> list[RobotState]:
        if not at_robot:
            return states
        if sensing.noise_tau <= 0.0:
            return [_perceive(s, sensing, rng) for s in states]
        drift[:] = [_drift(drift[0] if drift else None, n, sensing, dt, rng)]
        return [_offset(s, *drift[0][k]) for k, s in enumerate(states)]

    start = [_state(r.spec, k, 0.0) for r, k in zip(robots, ks, strict=True)]
    history: list[list[RobotState]] = [publish(start)]
    views: list[list[RobotState | None]] = [[None] * n for _ in range(n)]
    # with jitter: pending[i][j] = messages of j on their way to i, as (arrival step, state)
    pending: list[list[list[tuple[int, RobotState]]]] = [[[] for _ in range(n)] for _ in range(n)]
    arrived = np.zeros(n, dtype=bool)
    window = round(DEADLOCK_WINDOW_S / dt)
    moved = np.zeros((0, n))
    ended_by = "time_limit"
    last = 0
    any_sigma = False
    for t_idx in range(n_steps):
        t = t_idx * dt
        now_states = history[-1]
        delayed = history[max(0, len(history) - 1 - sensing.latency_steps)] if t_idx > 0 else history[0]
        cmds = []
        step_views: list[dict] = []
        for i, r in enumerate(robots):
            came: list[RobotState] = []
            for j in range(n):
                if j == i:
                    continue
                if sensing.jitter_steps:
                    sent = history[-1][j]
                    came += _deliver(pending[i][j], sent, t_idx, views[i], j, sensing, rng, at_robot)
                    continue
                got = delayed[j]
                if views[i][j] is None or not (sensing.drop_prob > 0 and rng.random() < sensing.drop_prob):
                    views[i][j] = _perceive(got, sensing, rng) if sensing.noisy and not at_robot else got
            others = tuple(v for j, v in enumerate(views[i]) if j != i and v is not None)
            obs = Observation(t, now_states[i], others, r.goal, r.spec, world, dt, tuple(came))
            t0 = time.perf_counter()
            cmd, mem[i] = decide(obs, mem[i])
            if record_timing:
                decide_ms[t_idx, i] = (time.perf_counter() - t0) * 1e3
            cmds.append(cmd)
            sv = getattr(mem[i].priority, "sigma_views", None)
            if sv is not None:
                any_sigma = True
            step_views.append(dict(sv) if sv else {})
        sigma_views.append(step_views)
        for i, r in enumerate(robots):
            ks[i] = step(ks[i], cmds[i], r.spec.limits, r.spec.model, dt)
        poses[t_idx + 1] = [(k.pose.x, k.pose.y, k.pose.theta) for k in ks]
        speeds[t_idx + 1] = [k.twist.speed for k in ks]
        history.append(publish([_state(r.spec, k, t + dt) for r, k in zip(robots, ks, strict=True)]))
        if len(history) > keep:
            history.pop(0)
        arrived |= np.hypot(*(poses[t_idx + 1, :, :2] - goals).T) < success_radius
        last = t_idx + 1
        step_move = np.hypot(*(poses[t_idx + 1, :, :2] - poses[t_idx, :, :2]).T)
        moved = np.vstack((moved[-(window - 1) :], step_move)) if window > 1 else step_move[None]
        if arrived.all():
            ended_by = "all_arrived"
            break
        if len(moved) >= window and np.all(moved[:, ~arrived].sum(axis=0) < DEADLOCK_MOTION_M):
            ended_by = "deadlock"
            break
    return EpisodeRecord(
        dt=dt,
        robot_ids=[r.spec.robot_id for r in robots],
        footprints=[r.spec.footprint for r in robots],
        goals=goals,
        poses=poses[: last + 1],
        speeds=speeds[: last + 1],
        walls=world.walls,
        time_limit=time_limit,
        ended_by=ended_by,
        decide_ms=decide_ms[:last] if record_timing else None,
        sigma_views=sigma_views if any_sigma else [],
        gap_line=gap_line,
        gap_width=gap_width,
        success_radius=success_radius,
        max_speeds=np.array([r.spec.limits.max_speed for r in robots]),
    )
