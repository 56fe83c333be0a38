"""Simulator throughput: agent-steps per wall second (robots × steps / wall s), and where the time goes.

Not a test: nothing here asserts on speed. Run from the repo root::

    python benchmarks/sim_throughput.py                     # 10 and 50 robots, snupi, ~1-2 min
    python benchmarks/sim_throughput.py --robots 10 50 --planner snupi only-local --json out.json

For each robot count the robots of trial ``--trial`` are built the way ``agentd run`` builds them
(``trial_robots(RunSpec(scenario, N, seed=S, planner=P), trial)``; Jackals, the scenario's default)
and simulated in-process (``simulate``, default sensing) for ``--time-limit`` simulated seconds
(default 10 s = 400 steps of 25 ms), at most ``--agent-steps`` robot-steps (default 8000, so 50
robots run 160 steps = 4 s and the script stays under ~3 min), or until the episode ends. 10 robots
run in ``doorway`` (or ``--scenario-10``); 50 run in ``doorway`` too (or ``--scenario-50``). When the
scenario's sampler refuses that many robots (it raises ``ScenarioError`` with the maximum), the robots
are put on a mirrored 1 m grid instead (:func:`mirrored_grid`; the JSON's ``placement`` says which and
why). Every robot, parked or not, calls ``decide()`` every step, as in the simulator.

* ``agent_steps_per_s``: from a run with ``record_timing=False`` (the headline number);
* ``decide_share``: the same episode again (same seed, so the same trajectory) with
  ``record_timing=True``: the summed ``decide_ms`` over that run's wall time; the rest is the
  simulator itself (sensing copies, kinematics, bookkeeping) and the timing overhead.

The output names the machine (CPU count, load average before and after, numpy/BLAS, thread
variables, git commit and uncommitted changes under ``agentd/``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from machine import loadavg, machine_info, minor_faults

from agentd.agent import PLANNERS, RobotSpec, WorldModel
from agentd.core.types import Pose
from agentd.sim.runner import RunSpec, robot_configs, trial_robots
from agentd.sim.scenario import ScenarioError, free_mask, load_scenario
from agentd.sim.simulator import DT, SimRobot, simulate


def mirrored_grid(spec: RunSpec, sc: Any) -> list[SimRobot]:
    """Fallback when the scenario's sampler cannot place ``spec.robots``: starts on a 1 m grid left of
    x = -1.5 m, nearest the map origin (the doorway's gap) first, each bound for its mirror image
    (-x, y), facing the origin; starts and goals at least the robot's clearance from the walls."""
    cfg = next(iter(robot_configs(spec).values()))
    x0, y0, _, y1 = sc.map_data().bounds()
    gx, gy = np.meshgrid(np.arange(math.ceil(x0), -1.5, 1.0), np.arange(math.ceil(y0), y1, 1.0))
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    clear = 0.5 * math.hypot(cfg.footprint.length, cfg.footprint.width) + 0.1
    ok = free_mask(sc, xy, clear) & free_mask(sc, xy * [-1.0, 1.0], clear)
    xy = xy[ok]
    xy = xy[np.lexsort((xy[:, 1], np.hypot(xy[:, 0], xy[:, 1])))]
    if len(xy) < spec.robots:
        raise SystemExit(f"{spec.scenario}: only {len(xy)} grid places for {spec.robots} robots")
    return [
        SimRobot(
            RobotSpec(f"r{i}", cfg, spec.planner),
            Pose(float(x), float(y), math.atan2(-y, -x)),
            (float(-x), float(y)),
        )
        for i, (x, y) in enumerate(xy[: spec.robots])
    ]


def run_case(scenario: str, n: int, planner: str, args: argparse.Namespace) -> dict[str, Any]:
    sc = load_scenario(scenario)
    world = WorldModel.from_map(sc.map_data(), zones=sc.zones)
    spec = RunSpec(scenario, n, seed=args.seed, planner=planner)
    try:
        robots = trial_robots(spec, args.trial)
        placement = f"trial_robots(RunSpec({scenario!r}, {n}, seed={args.seed}), {args.trial})"
    except ScenarioError as exc:
        robots = mirrored_grid(spec, sc)
        placement = f"mirrored 1 m grid (the scenario sampler refused: {exc})"
        print(f"  note: {scenario} N={n}: {placement}", flush=True)
    ss = np.random.SeedSequence([args.seed, args.trial, 1])  # the runner's sensing seed
    steps = min(round(args.time_limit / DT), max(1, args.agent_steps // n))
    kw = {
        "time_limit": steps * DT,
        "success_radius": sc.success_radius,
        "gap_line": sc.gap_line_tuple,
        "gap_width": sc.gap_width,
    }
    t0, c0, f0 = time.perf_counter(), time.process_time(), minor_faults()
    rec = simulate(world, robots, seed=ss, record_timing=False, **kw)
    wall, cpu, faults = time.perf_counter() - t0, time.process_time() - c0, minor_faults() - f0
    t0 = time.perf_counter()
    rec_t = simulate(world, robots, seed=ss, record_timing=True, **kw)
    wall_t = time.perf_counter() - t0
    decide_s = float(np.nansum(rec_t.decide_ms)) / 1e3
    calls = int(np.isfinite(rec_t.decide_ms).sum())
    agent_steps = n * rec.n_steps
    arrived = int((np.hypot(*(rec.poses[-1, :, :2] - rec.goals).T) < rec.success_radius).sum())
    return {
        "scenario": scenario,
        "robots": n,
        "planner": planner,
        "kind": robots[0].spec.config.kind,
        "placement": placement,
        "steps": int(rec.n_steps),
        "sim_s": round(rec.n_steps * DT, 3),
        "ended_by": rec.ended_by,
        "arrived": arrived,
        "wall_s": round(wall, 3),
        "cpu_s": round(cpu, 3),
        "cpu_per_wall": round(cpu / wall, 3),
        "minor_faults_per_agent_step": round(faults / max(n * rec.n_steps, 1), 1),
        "agent_steps": agent_steps,
        "agent_steps_per_s": round(agent_steps / wall, 1),
        "agent_steps_per_cpu_s": round(agent_steps / cpu, 1),
        "steps_per_s": round(rec.n_steps / wall, 2),
        "realtime_factor": round(rec.n_steps * DT / wall, 3),
        "timed_run": {
            "wall_s": round(wall_t, 3),
            "agent_steps_per_s": round(n * rec_t.n_steps / wall_t, 1),
            "decide_calls": calls,
            "decide_s": round(decide_s, 3),
            "decide_share": round(decide_s / wall_t, 4),
            "rest_share": round(1.0 - decide_s / wall_t, 4),
            "decide_mean_ms": round(1e3 * decide_s / max(calls, 1), 4),
            "same_trajectory": bool(rec_t.n_steps == rec.n_steps and np.array_equal(rec_t.poses, rec.poses)),
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--robots", type=int, nargs="+", default=[10, 50])
    ap.add_argument("--planner", nargs="+", default=["snupi"], choices=sorted(PLANNERS))
    ap.add_argument("--scenario-10", default="doorway", help="scenario for fewer than 34 robots")
    ap.add_argument("--scenario-50", default="doorway", help="scenario for 34 robots or more")
    ap.add_argument(
        "--time-limit", type=float, default=10.0, help="simulated seconds (default 10 = 400 steps)"
    )
    ap.add_argument(
        "--agent-steps",
        type=int,
        default=8000,
        help="cap robots × steps per run (default 8000: 400 steps for 10 robots, 160 for 50)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None, help="write the results as one JSON object")
    args = ap.parse_args(argv)

    info = machine_info()
    load0 = loadavg()
    dirty = ", ".join(info["agentd_uncommitted"]) or "none"
    print(
        f"machine: {info['cpu_count']} CPUs ({info['cpu']}), python {info['python']}, numpy {info['numpy']} "
        f"({info['blas']}), thread env {info['thread_env'] or 'unset'}"
    )
    print(f"code: {info['git_commit']}; uncommitted under agentd/: {dirty}")
    print(f"load average (1/5/15 min) at start: {load0}")
    t_start = time.perf_counter()
    results = []
    for n in args.robots:
        scenario = args.scenario_10 if n < 34 else args.scenario_50
        for p in args.planner:
            r = run_case(scenario, n, p, args)
            results.append(r)
            print(
                f"  {scenario} N={n} {p}: {r['agent_steps_per_s']:.0f} agent-steps/s "
                f"({r['steps']} steps in {r['wall_s']:.1f} s; "
                f"{r['agent_steps_per_cpu_s']:.0f} per CPU-second)",
                flush=True,
            )
    load1 = loadavg()
    total = time.perf_counter() - t_start

    print(
        f"\nsimulator throughput: ≤ {args.time_limit:g} s simulated and ≤ {args.agent_steps} robot-steps "
        "per run "
        f"(dt {DT * 1e3:g} ms), default sensing; cpu/wall < 1 = this process did not get a whole core"
    )
    print(
        f"{'scenario':<13} {'N':>3} {'planner':<10} {'steps':>5} {'wall s':>7} {'agent-steps/s':>13} "
        f"{'x realtime':>10} {'decide %':>8} {'rest %':>6} {'decide mean ms':>14} "
        f"{'cpu/wall':>8} {'faults/step':>11}  ended"
    )
    for r in results:
        tr = r["timed_run"]
        print(
            f"{r['scenario']:<13} {r['robots']:>3} {r['planner']:<10} {r['steps']:>5} {r['wall_s']:>7.2f} "
            f"{r['agent_steps_per_s']:>13.0f} {r['realtime_factor']:>10.2f} {100 * tr['decide_share']:>8.1f} "
            f"{100 * tr['rest_share']:>6.1f} {tr['decide_mean_ms']:>14.3f} "
            f"{r['cpu_per_wall']:>8.2f} {r['minor_faults_per_agent_step']:>11.0f}  "
            f"{r['ended_by']} ({r['arrived']} arrived)"
        )
    print(f"load average at end: {load1}; total {total:.0f} s")
    if args.json:
        doc = {
            "benchmark": "sim_throughput",
            "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "machine": info,
            "loadavg_start": load0,
            "loadavg_end": load1,
            "total_s": round(total, 1),
            "config": {
                "robots": args.robots,
                "planners": args.planner,
                "time_limit_s": args.time_limit,
                "agent_steps_cap": args.agent_steps,
                "seed": args.seed,
                "trial": args.trial,
            },
            "results": results,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
