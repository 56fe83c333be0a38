"""Run many simulated trials of a scenario, serially or in parallel, with reproducible seeds.

Trial k of a run with seed S draws everything (starts, goals, sensing noise) from
``numpy.random.SeedSequence([S, k])``, so a trial's result does not depend on which process runs
it or in which order: ``--jobs 1`` and ``--jobs N`` give identical metrics.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from agentd.agent import PLANNERS, RobotSpec, WorldModel
from agentd.core.config import RobotConfig, load_robot_config
from agentd.core.types import Pose
from agentd.sim.metrics import aggregate, episode_metrics
from agentd.sim.record import EpisodeRecord
from agentd.sim.scenario import Scenario, ScenarioError, check_fit, load_scenario, sample_trial
from agentd.sim.simulator import SensingModel, SimRobot, simulate


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines a batch of trials (all of it is reproducible from these fields).

    ``kinds``: robot kinds assigned round-robin to the robots (one kind for a plain fleet);
    ``overrides``: ``key.path=value`` robot-config overrides applied to every robot.
    """

    scenario: str
    robots: int
    trials: int = 25
    seed: int = 0
    planner: str = "snupi"
    kinds: tuple[str, ...] = ()
    speed_policy: str | None = None
    sensing: str = "default"
    overrides: tuple[str, ...] = field(default_factory=tuple)
    time_limit: float | None = None
    noise_pos: float | None = None  # m: the sensing model's position noise instead of its own

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ValueError(f"unknown planner {self.planner!r}; known: {', '.join(sorted(PLANNERS))}")
        if self.robots < 1:
            raise ValueError("--robots must be at least 1")
        if self.trials < 1:
            raise ValueError("--trials must be at least 1")
        self.sensing_model()

    def sensing_model(self) -> SensingModel:
        """The named sensing model, with ``noise_pos`` (m) as its position noise when set."""
        model = SensingModel.named(self.sensing)
        return model if self.noise_pos is None else model.with_noise_pos(self.noise_pos)


@lru_cache(maxsize=8)
def _scenario(name: str) -> Scenario:
    return load_scenario(name)


@lru_cache(maxsize=8)
def _world(name: str) -> WorldModel:
    sc = _scenario(name)
    return WorldModel.from_map(sc.map_data(), zones=sc.zones)


@lru_cache(maxsize=32)
def _config(kind: str, overrides: tuple[str, ...]) -> RobotConfig:
    return load_robot_config(kind, list(overrides))


def robot_configs(spec: RunSpec) -> dict[str, RobotConfig]:
    """The validated config of each kind in the run (speed policy override applied)."""
    sc = _scenario(spec.scenario)
    kinds = spec.kinds or (sc.default_kind,)
    overrides = spec.overrides + (
        (f"priority.speed_policy={spec.speed_policy}",) if spec.speed_policy else ()
    )
    out = {}
    for k in kinds:
        cfg = _config(k, overrides)
        check_fit(sc, cfg)
        out[k] = cfg
    return out


def trial_robots(spec: RunSpec, trial: int) -> list[SimRobot]:
    """The robots (spec, start, goal) of trial ``trial``."""
    sc = _scenario(spec.scenario)
    configs = robot_configs(spec)
    kinds = list(configs)
    ss = np.random.SeedSequence([spec.seed, trial])
    sample_seed = int(ss.generate_state(1)[0])
    # a mixed fleet is placed with the largest footprint's spacing, then kinds go round-robin
    biggest = max(kinds, key=lambda k: configs[k].footprint.length * configs[k].footprint.width)
    placed = sample_trial(sc, spec.robots, biggest, sample_seed)
    robots = []
    for i, r in enumerate(placed):
        cfg = configs[kinds[i % len(kinds)]]
        robots.append(SimRobot(RobotSpec(r.robot_id, cfg, spec.planner), Pose(*r.start), tuple(r.goal)))
    return robots


def run_trial(
    spec: RunSpec, trial: int, keep_record: bool = False
) -> tuple[dict[str, Any], EpisodeRecord | None]:
    """Simulate trial ``trial`` and return its metrics (and the record if asked)."""
    sc = _scenario(spec.scenario)
    world = _world(spec.scenario)
    robots = trial_robots(spec, trial)
    ss = np.random.SeedSequence([spec.seed, trial, 1])
    rec = simulate(
        world,
        robots,
        time_limit=spec.time_limit or sc.time_limit,
        sensing=spec.sensing_model(),
        seed=ss,
        success_radius=sc.success_radius,
        gap_line=sc.gap_line_tuple,
        gap_width=sc.gap_width,
    )
    m = episode_metrics(rec)
    m["trial"] = trial
    return m, (rec if keep_record else None)


def _run_one(args: tuple[RunSpec, int, bool]) -> tuple[dict[str, Any], EpisodeRecord | None]:
    return run_trial(*args)


def iter_trials(
    spec: RunSpec, jobs: int | None = None, keep_records: bool = False, only: Sequence[int] | None = None
) -> Iterator[tuple[dict[str, Any], EpisodeRecord | None]]:
    """Yield (metrics, record) per trial in trial order, using ``jobs`` processes (default: all cores).

    ``only``: these trial numbers (each in ``range(spec.trials)``), in the order given, instead of
    every trial; a trial's result does not depend on which others run."""
    # validate up front, in this process, so errors are reported once and clearly
    robot_configs(spec)
    trial_robots(spec, 0)
    trials = list(range(spec.trials)) if only is None else [int(k) for k in only]
    bad = [k for k in trials if not 0 <= k < spec.trials]
    if bad:
        raise ValueError(f"trials {bad} are outside 0..{spec.trials - 1}")
    jobs = jobs or os.cpu_count() or 1
    work = [(spec, k, keep_records) for k in trials]
    if jobs <= 1 or len(work) <= 1:
        for w in work:
            yield _run_one(w)
        return
    with ProcessPoolExecutor(max_workers=min(jobs, len(work))) as pool:
        yield from pool.map(_run_one, work)


def run_trials(
    spec: RunSpec,
    jobs: int | None = None,
    keep_records: bool = False,
    on_trial: Callable[[int, dict[str, Any]], None] | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]], list[EpisodeRecord]]:
    """Run every trial; return (aggregate metrics, per-trial metrics, records if kept)."""
    per: list[dict[str, Any]] = []
    recs: list[EpisodeRecord] = []
    for k, (m, rec) in enumerate(iter_trials(spec, jobs, keep_records)):
        per.append(m)
        if rec is not None:
            recs.append(rec)
        if on_trial is not None:
            on_trial(k, m)
    agg = aggregate([{k: v for k, v in m.items() if k != "trial"} for m in per])
    return agg, per, recs


__all__ = [
    "RunSpec",
    "ScenarioError",
    "iter_trials",
    "robot_configs",
    "run_trial",
    "run_trials",
    "trial_robots",
]
