"""How long one ``decide()`` call takes with 10 robots in view.

Not a test: nothing here asserts on speed. Run from the repo root::

    python benchmarks/decide_timing.py                      # both planners, ~1-2 min
    python benchmarks/decide_timing.py --planner snupi --calls 5000 --json out.json

What is measured (wall time, ``time.perf_counter_ns`` around the ``decide`` call only):

* ``doorway / episode``: the bundled ``doorway`` scenario, 10 Jackals placed by
  ``sample_trial(load_scenario("doorway"), 10, "jackal", seed)``, simulated closed loop
  (``simulate(..., record_timing=True)``) for ``--doorway-time`` simulated seconds; the distribution
  of ``EpisodeRecord.decide_ms`` over every robot and step (each call sees the 9 others), and
  separately over the calls of robots not yet arrived (a parked robot's call is cheap).
* ``doorway / snapshot``: one state of that episode, the robot with the most others within 4 m
  (ties: the one nearest the door; the first of the 50 best whose decide takes the full ``goto``
  path, not a cheap turn in place or halt) at one step; its observation (own state now, the others one
  cycle late, as the simulator gives them) is decided ``--warmup`` times (memory fed back, so the
  plan is cached), then ``--calls`` timed calls with that warm memory, each identical work.
* ``GDC3 / build``: the one-time ``WorldModel.from_map`` (wall point cloud + k-d tree over 5647
  segments) and ``derive_zones`` cost on UT's GDC 3rd floor (``shared/data/maps/amrl/GDC3``).
* ``GDC3 / snapshot``: a corridor node of the navigation graph (degree 2, straight, narrow; picked
  automatically, or ``--gdc3-node``), the measured robot on it heading for the farthest reachable
  node, 9 others in single file along the corridor within 4 m (0.8 m apart, on graph edges, all
  clear of the walls), all driving the same way; repeated calls as above.
* ``GDC3 / episode``: those 10 robots simulated closed loop for ``--gdc3-time`` s toward far goals
  (distinct graph nodes), the ``decide_ms`` distribution as for the doorway.

The output (table and ``--json``) names the machine: CPU count, load average before and after,
numpy and its BLAS, thread environment variables, and the git commit with any uncommitted changes
under ``agentd/`` (so a number can be traced to the code it measured).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from machine import loadavg, machine_info, minor_faults

from agentd.agent import Memory, Observation, RobotSpec, WorldModel, decide
from agentd.core.config import load_robot_config
from agentd.core.types import Pose, RobotState, Twist
from agentd.sim.scenario import load_scenario, sample_trial
from agentd.sim.simulator import DT, SimRobot, simulate
from agentd.world import derive_zones, free_width, load_map

PLANNERS = ("snupi", "only-local")
KIND = "jackal"
N_ROBOTS = 10
NEAR_M = 4.0
HEAD = ("p50", "p90", "p99", "max")
SNAPSHOT_SPEED = 0.8  # m/s of every robot in the GDC3 snapshot
CORRIDOR_SPACING = 0.8  # m between robot centres in the GDC3 corridor (Jackal length 0.5 m)
CORRIDOR_OFFSETS = tuple(
    CORRIDOR_SPACING * k for k in (-4, -3, -2, -1, 1, 2, 3, 4, 5)
)  # arc length (m) of the 9 others from the measured robot along the corridor (+ = ahead)


# ---------------------------------------------------------------------------------------- machine


# ------------------------------------------------------------------------------------------ stats


def stats(ms: np.ndarray) -> dict[str, Any]:
    ms = np.asarray(ms, dtype=float)
    ms = ms[np.isfinite(ms)]
    if ms.size == 0:
        return {"n": 0}
    p50, p90, p99 = np.percentile(ms, [50, 90, 99])
    return {
        "n": int(ms.size),
        "min_ms": round(float(ms.min()), 4),
        "mean_ms": round(float(ms.mean()), 4),
        "p50_ms": round(float(p50), 4),
        "p90_ms": round(float(p90), 4),
        "p99_ms": round(float(p99), 4),
        "max_ms": round(float(ms.max()), 4),
    }


def time_calls(obs: Observation, warmup: int, calls: int) -> tuple[dict[str, Any], str, float]:
    """Warm up (memory fed back), then time ``calls`` identical calls from the warm memory.

    Returns (stats, status of the timed calls, the very first (cold) call in ms, plan included)."""
    mem = Memory()
    t0 = time.perf_counter_ns()
    _, mem = decide(obs, mem)
    first_ms = (time.perf_counter_ns() - t0) / 1e6
    for _ in range(max(warmup - 1, 0)):
        _, mem = decide(obs, mem)
    warm = mem
    out = np.empty(calls)
    status = ""
    w0, c0, f0 = time.perf_counter(), time.process_time(), minor_faults()
    for k in range(calls):
        t0 = time.perf_counter_ns()
        _, m = decide(obs, warm)
        out[k] = (time.perf_counter_ns() - t0) / 1e6
        status = m.status
    st = stats(out)
    st["cpu_per_wall"] = round((time.process_time() - c0) / (time.perf_counter() - w0), 3)
    st["minor_faults_per_call"] = round((minor_faults() - f0) / max(calls, 1), 1)
    return st, status, first_ms


def episode_stats(rec: Any) -> dict[str, Any]:
    """decide_ms over all calls, and over the calls of robots not yet within the success radius."""
    d = rec.decide_ms
    dist = np.hypot(*(rec.poses[:-1, :, :2] - rec.goals[None]).transpose(2, 0, 1))
    active = dist >= rec.success_radius
    return {
        "steps": int(rec.n_steps),
        "sim_s": round(rec.n_steps * rec.dt, 3),
        "ended_by": rec.ended_by,
        "arrived": int((np.hypot(*(rec.poses[-1, :, :2] - rec.goals).T) < rec.success_radius).sum()),
        "all": stats(d),
        "active": stats(d[active]),
    }


# ---------------------------------------------------------------------------------------- doorway


def _state(spec: RobotSpec, x: float, y: float, th: float, v: float, w: float, t: float) -> RobotState:
    return RobotState(
        spec.robot_id, Pose(x, y, th), Twist(v, 0.0, w), spec.footprint, spec.limits.max_speed, t
    )


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def snapshot_from_record(rec: Any, robots: list[SimRobot], world: WorldModel, zone_xy: np.ndarray):
    """One robot's observation at one step of the episode: the most others within 4 m, then nearest
    the door; among the best 50 such states the first whose warm decide is ``goto`` (the full
    rollout path, not a cheap turn in place or halt) wins, else the best one (see module doc)."""
    poses, goals = rec.poses, rec.goals
    cands = []
    for t in range(40, rec.n_steps):
        xy = poses[t, :, :2]
        d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        for i in range(len(robots)):
            if math.hypot(*(xy[i] - goals[i])) < 1.0:
                continue
            near = int((d[i] < NEAR_M).sum() - 1)
            cands.append(((near, -math.hypot(*(xy[i] - zone_xy))), t, i))
    if not cands:
        raise SystemExit("doorway episode too short for a snapshot (raise --doorway-time)")
    cands.sort(key=lambda c: c[0], reverse=True)

    def st(j: int, k: int) -> RobotState:
        x, y, th = poses[k, j]
        w = _wrap(th - poses[k - 1, j, 2]) / rec.dt
        return _state(robots[j].spec, x, y, th, float(rec.speeds[k, j]), w, k * rec.dt)

    def obs_of(t: int, i: int) -> Observation:
        own = st(i, t)
        others = tuple(st(j, t - 1) for j in range(len(robots)) if j != i)
        return Observation(t * rec.dt, own, others, robots[i].goal, robots[i].spec, world, rec.dt)

    chosen = cands[0]
    for c in cands[:50]:
        obs, mem = obs_of(c[1], c[2]), Memory()
        for _ in range(10):
            _, mem = decide(obs, mem)
        if mem.status == "goto":
            chosen = c
            break
    (near, _), t, i = chosen
    obs = obs_of(t, i)
    where = {
        "robot": robots[i].spec.robot_id,
        "t_s": round(t * rec.dt, 3),
        "xy": [round(float(v), 2) for v in obs.own.pose.xy],
    }
    return obs, near, where


def bench_doorway(planner: str, args: argparse.Namespace) -> list[dict[str, Any]]:
    sc = load_scenario("doorway")
    world = WorldModel.from_map(sc.map_data(), zones=sc.zones)
    cfg = load_robot_config(KIND)
    placed = sample_trial(sc, N_ROBOTS, KIND, args.seed)
    robots = [SimRobot(RobotSpec(r.robot_id, cfg, planner), Pose(*r.start), tuple(r.goal)) for r in placed]
    t0, c0 = time.perf_counter(), time.process_time()
    rec = simulate(
        world,
        robots,
        time_limit=args.doorway_time,
        seed=args.seed,
        success_radius=sc.success_radius,
        gap_line=sc.gap_line_tuple,
        gap_width=sc.gap_width,
        record_timing=True,
    )
    wall = time.perf_counter() - t0
    ep = {"scenario": "doorway", "planner": planner, "case": "episode", "wall_s": round(wall, 2)}
    ep["cpu_per_wall"] = round((time.process_time() - c0) / wall, 3)
    ep.update(episode_stats(rec))
    zone_xy = sc.zones[0].centroid if sc.zones else np.zeros(2)
    obs, near, where = snapshot_from_record(rec, robots, world, np.asarray(zone_xy, dtype=float))
    st, status, first = time_calls(obs, args.warmup, args.calls)
    snap = {
        "scenario": "doorway",
        "planner": planner,
        "case": "snapshot",
        "others_within_4m": near,
        "where": where,
        "status": status,
        "first_call_ms": round(first, 4),
        "warmup": args.warmup,
        "all": st,
    }
    return [ep, snap]


# ------------------------------------------------------------------------------------------- GDC3


def shared_dir() -> Path:
    for p in (Path(__file__).resolve().parents[2] / "shared", Path("../shared").resolve()):
        if p.is_dir():
            return p
    raise SystemExit("shared/ not found (looked beside the repo and at ../shared)")


def _neighbours(graph: Any, n: int) -> list[int]:
    e = graph.edges
    return [int(b if a == n else a) for a, b in e if n in (a, b)]


def _walk(graph: Any, prev: int, cur: int, reach: float) -> list[np.ndarray]:
    """Points from node ``prev`` through ``cur`` onward, continuing straight-ish, until ``reach`` m."""
    pts = [graph.nodes[prev], graph.nodes[cur]]
    total = float(np.hypot(*(pts[1] - pts[0])))
    seen = {prev, cur}
    while total < reach:
        d0 = pts[-1] - pts[-2]
        d0 = d0 / np.hypot(*d0)
        best, best_cos = None, 0.9
        for nb in _neighbours(graph, cur):
            if nb in seen:
                continue
            d1 = graph.nodes[nb] - graph.nodes[cur]
            c = float(np.dot(d0, d1) / max(np.hypot(*d1), 1e-9))
            if c > best_cos:
                best, best_cos = nb, c
        if best is None:
            break
        seen.add(best)
        pts.append(graph.nodes[best])
        total += float(np.hypot(*(pts[-1] - pts[-2])))
        cur = best
    return pts


def _at(poly: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    seg = np.diff(poly, axis=0)
    ln = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(ln)])
    k = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1))
    u = seg[k] / ln[k]
    return poly[k] + u * (s - cum[k]), u


def _plan_len(graph: Any, a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray | None]:
    try:
        p = graph.plan(a, b)
    except ValueError:
        return -1.0, None
    return float(np.hypot(*np.diff(p, axis=0).T).sum()), p


def corridor_layout(md: Any, world: WorldModel, clearance: float, node: int | None) -> dict[str, Any]:
    """Pick a straight, narrow degree-2 node and place 10 robots along its corridor (see module doc)."""
    g = md.graph
    cands = [node] if node is not None else [int(n) for n in np.where(g.degrees == 2)[0]]
    best = None
    lo, hi = -min(CORRIDOR_OFFSETS), max(CORRIDOR_OFFSETS)
    for n in cands:
        nbs = _neighbours(g, n)
        if len(nbs) != 2:
            continue
        a, b = nbs
        da, db = g.nodes[a] - g.nodes[n], g.nodes[b] - g.nodes[n]
        if np.dot(da, db) / (np.hypot(*da) * np.hypot(*db)) > -0.95:
            continue
        back = _walk(g, n, a, lo + 0.5)[::-1]
        front = _walk(g, n, b, hi + 0.5)
        poly = np.array([*back[:-1], *front])
        s0 = float(np.hypot(*np.diff(np.array(back), axis=0).T).sum())
        total = float(np.hypot(*np.diff(poly, axis=0).T).sum())
        # either way round: + is toward b; flip if the far end only fits the other way
        for sign in (1.0, -1.0):
            ss = [s0 + sign * o for o in (0.0, *CORRIDOR_OFFSETS)]
            if min(ss) < 0 or max(ss) > total:
                continue
            at = [_at(poly, s) for s in ss]
            xy = np.array([p for p, _ in at])
            tan = np.array([u * sign for _, u in at])
            dwall, _ = world.cloud.tree.query(xy)
            if np.min(dwall) < clearance:
                continue
            width = float(np.median(free_width(md.walls, xy, tan, window=0.3)[0]))
            key = (width, n)
            if best is None or key < best[0]:
                best = (key, n, xy, tan, width)
            break
    if best is None:
        raise SystemExit("no straight corridor node with room for 10 robots found (try --gdc3-node)")
    _, n, xy, tan, width = best
    # goals: far graph nodes whose plan leaves in the driving direction, farthest first, ≥ 1.5 m apart
    order = []
    for k in range(g.num_nodes):
        length, plan = _plan_len(g, xy[0], g.nodes[k])
        if plan is None or length < 8.0:
            continue
        first = plan[min(2, len(plan) - 1)] - plan[0]
        if np.dot(first, tan[0]) <= 0:
            continue
        order.append((length, k))
    order.sort(reverse=True)
    goals: list[int] = []
    for _, k in order:
        if all(np.hypot(*(g.nodes[k] - g.nodes[j])) >= 1.5 for j in goals):
            goals.append(k)
        if len(goals) == N_ROBOTS:
            break
    while len(goals) < N_ROBOTS:  # small graph: reuse the farthest ones (robots just share goals)
        goals.append(goals[len(goals) % max(len(goals), 1)])
    return {"node": n, "xy": xy, "tangent": tan, "median_width_m": width, "goal_nodes": goals}


def bench_gdc3(planners: tuple[str, ...], args: argparse.Namespace) -> list[dict[str, Any]]:
    path = shared_dir() / "data" / "maps" / "amrl" / "GDC3"
    t0 = time.perf_counter()
    md = load_map(str(path))
    t_load = time.perf_counter() - t0
    segs = md.walls
    nondeg = int((np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]) > 1e-9).sum())
    cfg = load_robot_config(KIND)
    t0 = time.perf_counter()
    zones = tuple(derive_zones(md, cfg.footprint.width, cfg.planner.obstacle_margin))
    t_zones = time.perf_counter() - t0
    t0 = time.perf_counter()
    world = WorldModel.from_map(md, zones=zones)
    t_world = time.perf_counter() - t0
    build = {
        "scenario": "GDC3",
        "planner": "-",
        "case": "build",
        "wall_segments_nondegenerate": nondeg,
        "wall_points": len(world.cloud.points),
        "graph": {"nodes": md.graph.num_nodes, "edges": md.graph.num_edges},
        "zones": len(zones),
        "load_map_s": round(t_load, 4),
        "derive_zones_s": round(t_zones, 4),
        "worldmodel_from_map_s": round(t_world, 4),
    }
    radius = cfg.footprint_obj().radius
    lay = corridor_layout(md, world, radius + 0.05, args.gdc3_node)
    build["corridor"] = {
        "node": lay["node"],
        "xy": [round(float(v), 2) for v in lay["xy"][0]],
        "median_free_width_m": round(lay["median_width_m"], 2),
        "goal_nodes": lay["goal_nodes"],
        "others_offsets_m": list(CORRIDOR_OFFSETS),
    }
    out = [build]
    for planner in planners:
        robots = []
        for k, (p, u) in enumerate(zip(lay["xy"], lay["tangent"], strict=True)):
            spec = RobotSpec(f"r{k}", cfg, planner)
            th = math.atan2(u[1], u[0])
            robots.append(
                SimRobot(
                    spec,
                    Pose(float(p[0]), float(p[1]), th),
                    tuple(float(v) for v in md.graph.nodes[lay["goal_nodes"][k]]),
                )
            )
        # snapshot: a platoon driving along the corridor, everyone at 0.8 m/s (gaps 0.3 m: still "goto")
        states = [
            _state(r.spec, r.start.x, r.start.y, r.start.theta, SNAPSHOT_SPEED, 0.0, 1.0)
            for k, r in enumerate(robots)
        ]
        others = tuple(replace(s, stamp=1.0 - DT) for s in states[1:])
        obs = Observation(1.0, states[0], others, robots[0].goal, robots[0].spec, world, DT)
        st, status, first = time_calls(obs, args.warmup, args.calls)
        own = obs.own.pose
        near = sum(math.hypot(o.pose.x - own.x, o.pose.y - own.y) < NEAR_M + 1e-6 for o in others)
        out.append(
            {
                "scenario": "GDC3",
                "planner": planner,
                "case": "snapshot",
                "others_within_4m": near,
                "status": status,
                "first_call_ms": round(first, 4),
                "warmup": args.warmup,
                "all": st,
            }
        )
        t0, c0 = time.perf_counter(), time.process_time()
        rec = simulate(world, robots, time_limit=args.gdc3_time, seed=args.seed, record_timing=True)
        wall = time.perf_counter() - t0
        ep = {
            "scenario": "GDC3",
            "planner": planner,
            "case": "episode",
            "wall_s": round(wall, 2),
            "cpu_per_wall": round((time.process_time() - c0) / wall, 3),
        }
        ep.update(episode_stats(rec))
        out.append(ep)
    return out


# ------------------------------------------------------------------------------------------- main


def _row(r: dict[str, Any]) -> str:
    s = r.get("all", {})
    extra = ""
    if r["case"] == "snapshot":
        extra = (
            f"{r['others_within_4m']} within 4 m, status {r['status']}, "
            f"first call {r['first_call_ms']:.2f} ms"
        )
    elif r["case"] == "episode":
        a = r["active"]
        extra = (
            f"{r['steps']} steps ({r['ended_by']}, {r['arrived']}/10 arrived); "
            f"not-arrived only: p50 {a.get('p50_ms', math.nan):.2f} p99 {a.get('p99_ms', math.nan):.2f}"
        )
    return (
        f"{r['scenario']:<8} {r['planner']:<10} {r['case']:<9} {s.get('n', 0):>6} "
        f"{s.get('p50_ms', float('nan')):>7.3f} {s.get('p90_ms', float('nan')):>7.3f} "
        f"{s.get('p99_ms', float('nan')):>7.3f} {s.get('max_ms', float('nan')):>7.2f} "
        f"{r.get('cpu_per_wall', s.get('cpu_per_wall', float('nan'))):>8.2f}  {extra}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--planner", choices=[*PLANNERS, "both"], default="both")
    ap.add_argument("--calls", type=int, default=2000, help="timed calls per snapshot (default 2000)")
    ap.add_argument("--warmup", type=int, default=200, help="warm-up calls per snapshot (default 200)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--doorway-time", type=float, default=30.0, help="simulated s of the doorway episode")
    ap.add_argument("--gdc3-time", type=float, default=15.0, help="simulated s of the GDC3 episode")
    ap.add_argument("--gdc3-node", type=int, default=None, help="corridor node (default: picked)")
    ap.add_argument("--json", type=Path, default=None, help="write the results as one JSON object")
    args = ap.parse_args(argv)
    planners = PLANNERS if args.planner == "both" else (args.planner,)

    info = machine_info()
    load0 = loadavg()
    print(
        f"machine: {info['cpu_count']} CPUs ({info['cpu']}), python {info['python']}, numpy {info['numpy']} "
        f"({info['blas']}), thread env {info['thread_env'] or 'unset'}"
    )
    dirty = ", ".join(info["agentd_uncommitted"]) or "none"
    print(f"code: {info['git_commit']}; uncommitted under agentd/: {dirty}")
    print(f"load average (1/5/15 min) at start: {load0}")
    t_start = time.perf_counter()
    results: list[dict[str, Any]] = []
    for p in planners:
        results += bench_doorway(p, args)
    results += bench_gdc3(planners, args)
    load1 = loadavg()
    total = time.perf_counter() - t_start

    print(f"\ndecide() wall time per call (ms), {N_ROBOTS} {KIND}s, {args.calls} timed calls per snapshot")
    print("(cpu/wall: CPU time this process got per wall second; < 1 means other load took the core)")
    print(
        f"{'scenario':<8} {'planner':<10} {'case':<9} {'calls':>6} "
        + " ".join(f"{c:>7}" for c in HEAD)
        + f" {'cpu/wall':>8}"
    )
    for r in results:
        if r["case"] != "build":
            print(_row(r))
    b = next(r for r in results if r["case"] == "build")
    print(
        f"\nGDC3 ({b['wall_segments_nondegenerate']} wall segments, {b['wall_points']} wall points, "
        f"{b['zones']} derived zones): load_map {b['load_map_s'] * 1e3:.0f} ms, "
        f"WorldModel.from_map {b['worldmodel_from_map_s'] * 1e3:.0f} ms, "
        f"derive_zones {b['derive_zones_s'] * 1e3:.0f} ms; "
        f"corridor node {b['corridor']['node']} at {b['corridor']['xy']} "
        f"(median free width {b['corridor']['median_free_width_m']} m)"
    )
    print(f"load average at end: {load1}; total {total:.0f} s")
    if args.json:
        doc = {
            "benchmark": "decide_timing",
            "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "machine": info,
            "loadavg_start": load0,
            "loadavg_end": load1,
            "total_s": round(total, 1),
            "config": {
                "robots": N_ROBOTS,
                "kind": KIND,
                "calls": args.calls,
                "warmup": args.warmup,
                "seed": args.seed,
                "doorway_time_s": args.doorway_time,
                "gdc3_time_s": args.gdc3_time,
                "planners": list(planners),
            },
            "results": results,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
