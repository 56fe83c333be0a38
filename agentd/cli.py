"""The ``agentd`` command line (typer). Every command has ``--help``; ``--json`` prints one JSON object.

Errors in user input (unknown scenario or map, a robot kind that does not fit, a bad config key)
print one clear message on stderr and exit with status 2; nothing is half-written.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from agentd import __version__
from agentd.sim.metrics import METRIC_NAMES as METRIC_ORDER

app = typer.Typer(
    name="agentd",
    help=(
        "Decentralized navigation for robots that do not trust each other through social mini-games "
        "(doorways, intersections, hallways): auction priority + local planner. "
        "Simulate with 'agentd run', run real daemons with 'agentd start' / 'agentd scenario', "
        "list maps with 'agentd maps'."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
maps_app = typer.Typer(help="List the bundled maps and scenarios, or inspect a map's conflict zones.")
app.add_typer(maps_app, name="maps")

EXIT_USAGE = 2


def _fail(msg: str, code: int = EXIT_USAGE) -> typer.Exit:
    typer.echo(f"agentd: error: {msg}", err=True)
    return typer.Exit(code)


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items() if not str(k).startswith("_")}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if hasattr(v, "item"):
        return _jsonable(v.item())
    return v


def _version(value: bool) -> None:
    if value:
        typer.echo(f"agentd {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """agentd: decentralized bi-level navigation for social mini-games."""


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def _run_spec(
    scenario: str,
    robots: int | None,
    trials: int,
    seed: int,
    planner: str,
    kind: str | None,
    speed_policy: str | None,
    overrides: list[str] | None,
    time_limit: float | None,
    sensing: str = "default",
    noise_pos: float | None = None,
) -> tuple[Any, Any]:
    """The scenario and a validated RunSpec from CLI options; a user error exits with status 2."""
    from agentd.core.config import ConfigError
    from agentd.sim.runner import RunSpec, robot_configs, trial_robots
    from agentd.sim.scenario import ScenarioError, load_scenario
    from agentd.world import MapError

    try:
        sc = load_scenario(scenario)
        spec = RunSpec(
            scenario=str(sc.path) if Path(scenario).exists() else scenario,
            robots=robots or sc.default_robots,
            trials=trials,
            seed=seed,
            planner=planner,
            kinds=tuple(k.strip() for k in kind.split(",") if k.strip()) if kind else (),
            speed_policy=speed_policy,
            sensing=sensing,
            overrides=tuple(overrides or ()),
            time_limit=time_limit,
            noise_pos=noise_pos,
        )
        robot_configs(spec)
        trial_robots(spec, 0)
    except (ScenarioError, MapError, ConfigError, ValueError) as exc:
        raise _fail(str(exc)) from None
    return sc, spec


@app.command()
def run(
    scenario: Annotated[
        str, typer.Argument(help="Bundled scenario name (see 'agentd maps') or a .scenario.yaml path.")
    ],
    robots: Annotated[
        int | None, typer.Option("--robots", "-n", help="Robots per trial (default: the scenario's).")
    ] = None,
    trials: Annotated[int, typer.Option("--trials", "-k", help="Number of trials.")] = 1,
    seed: Annotated[int, typer.Option("--seed", "-s", help="Seed: same seed, same result.")] = 0,
    planner: Annotated[
        str, typer.Option(help="Planner: 'snupi' (auction priority + local planner) or 'only-local'.")
    ] = "snupi",
    kind: Annotated[
        str | None,
        typer.Option(help="Robot kind(s), e.g. jackal, or f110,jackal,spot for a mixed fleet (round-robin)."),
    ] = None,
    speed_policy: Annotated[
        str | None,
        typer.Option(
            "--speed-policy",
            help="How σ limits speed: 'by-zone-kind' (default: the robot config's; gated-headway in a "
            "passage zone, inverse-sigma at a junction), 'gated-headway', 'headway' or 'inverse-sigma' "
            "(the paper's V_MAX/σ), in every zone.",
        ),
    ] = None,
    sensing: Annotated[
        str,
        typer.Option(
            help="Sensing model: 'default' (others seen one cycle late), 'noisy' (2 cm position "
            "noise drawn by every observer on what it receives, 100 ms latency), 'localization' "
            "(2 cm noise in every robot's own localization, which it plans with and gossips, so all "
            "receive the same message; 100 ms latency), 'jitter' (localization, and 0-50 ms more "
            "latency drawn per receiver and message) or 'faulty' "
            "(noisy, plus 0.02 rad heading and 0.02 m/s speed noise and 5% drops)."
        ),
    ] = "default",
    noise_pos: Annotated[
        float | None,
        typer.Option(
            "--noise-pos",
            help="Position noise (m, standard deviation) of the sensing model instead of its 2 cm: "
            "how σ agreement degrades with it. Only with a model that has position noise.",
        ),
    ] = None,
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", help="Parallel processes (default: all cores).")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the aggregate metrics as one JSON object.")
    ] = False,
    per_trial: Annotated[
        bool, typer.Option("--per-trial", help="With --json: include each trial's metrics.")
    ] = False,
    plot: Annotated[
        Path | None,
        typer.Option(help="Draw the map and every robot's trajectory (first ≤ 9 trials) to this PNG."),
    ] = None,
    queue_plot: Annotated[
        Path | None,
        typer.Option(
            help="Draw the first trial over time to this PNG: each robot's distance to the nearest "
            "conflict zone above its speed (who waits where, and the gaps between crossings)."
        ),
    ] = None,
    overrides: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a robot config value, e.g. --set planner.carrot_dist=1.5."),
    ] = None,
    time_limit: Annotated[
        float | None, typer.Option(help="Episode time limit in seconds (default: the scenario's).")
    ] = None,
) -> None:
    """Simulate a scenario in-process (lockstep, dt = 25 ms) and report the metrics of DESIGN.md §3.

    Example: agentd run doorway --robots 5 --trials 25 --seed 1 --json
    """
    from agentd.sim.runner import run_trials

    sc, spec = _run_spec(
        scenario, robots, trials, seed, planner, kind, speed_policy, overrides, time_limit, sensing, noise_pos
    )

    if queue_plot is not None and not sc.zones:
        raise typer.BadParameter(f"scenario {sc.name!r} has no conflict zones", param_hint="--queue-plot")
    label = f"{sc.name}: {spec.robots} robots × {spec.trials} trials ({spec.planner})"
    with typer.progressbar(length=spec.trials, label=label, file=sys.stderr) as bar:
        agg, per, recs = run_trials(
            spec,
            jobs=jobs,
            keep_records=plot is not None or queue_plot is not None,
            on_trial=lambda k, m: bar.update(1),
        )

    if plot is not None:
        from agentd.sim.plot import plot_episodes

        titles = [f"trial {m['trial']}: {'ok' if m['success'] else 'FAIL'}" for m in per[:9]]
        plot_episodes(
            recs[:9],
            sc.walls,
            plot,
            zones=list(sc.zones),
            titles=titles,
            suptitle=label,
            graph=sc.map_data().graph.edge_segments(),
        )
    if queue_plot is not None:
        from agentd.sim.plot import plot_queue

        first = per[0]
        plot_queue(
            recs[0],
            queue_plot,
            list(sc.zones),
            title=f"{label}, trial {first['trial']}: {'ok' if first['success'] else 'FAIL'}",
        )
    out = {
        "scenario": sc.name,
        "robots": spec.robots,
        "trials": spec.trials,
        "seed": spec.seed,
        "planner": spec.planner,
        "kinds": list(spec.kinds) or [sc.default_kind],
        "speed_policy": speed_policy,
        "sensing": sensing,
        "noise_pos_m": spec.sensing_model().noise_pos,
        **agg,
    }
    if as_json:
        if per_trial:
            out["per_trial"] = per
        typer.echo(json.dumps(_jsonable(out), sort_keys=False))
        return
    typer.echo(label)
    for k in METRIC_ORDER:
        typer.echo(f"  {k:18s} {_fmt(agg.get(k))}")
    if plot is not None:
        typer.echo(f"  plot written to {plot}")
    if queue_plot is not None:
        typer.echo(f"  queue plot written to {queue_plot}")


@maps_app.callback(invoke_without_command=True)
def maps_list(
    ctx: typer.Context,
    as_json: Annotated[bool, typer.Option("--json", help="Print as one JSON object.")] = False,
) -> None:
    """List the bundled maps and scenarios."""
    if ctx.invoked_subcommand is not None:
        return
    from agentd.sim.scenario import list_bundled_scenarios, load_scenario
    from agentd.world import list_bundled_maps

    scenarios = []
    for name in list_bundled_scenarios():
        sc = load_scenario(name)
        scenarios.append(
            {
                "name": name,
                "map": sc.map_name,
                "kinds": list(sc.kinds or ()),
                "default_kind": sc.default_kind,
                "default_robots": sc.default_robots,
                "zones": [z.name for z in sc.zones],
                "gap_width": sc.gap_width,
                "description": getattr(sc.spec, "description", None),
            }
        )
    maps = list_bundled_maps()
    if as_json:
        typer.echo(json.dumps({"maps": maps, "scenarios": scenarios}))
        return
    typer.echo("Bundled scenarios:")
    for s in scenarios:
        gap = f", gap {s['gap_width']} m" if s["gap_width"] else ""
        kinds = ",".join(s["kinds"]) or "any"
        typer.echo(
            f"  {s['name']:18s} kinds {kinds}; {s['default_robots']} {s['default_kind']} by default{gap}"
        )
    typer.echo("Bundled maps: " + ", ".join(maps))
    typer.echo("Any map folder or .vectormap.txt path works too (UT AMRL format).")


@maps_app.command("zones")
def maps_zones(
    map_name: Annotated[
        str, typer.Argument(metavar="MAP", help="Bundled map name or path (folder or .vectormap.txt).")
    ],
    plot: Annotated[Path | None, typer.Option(help="Draw the map and its zones to this PNG.")] = None,
    kind: Annotated[
        str, typer.Option(help="Robot kind whose width (+ margins) sets the narrow-passage rule.")
    ] = "jackal",
    as_json: Annotated[bool, typer.Option("--json", help="Print the zones as one JSON object.")] = False,
) -> None:
    """Show the conflict zones of a map: a scenario's own zones, or zones derived by DESIGN.md §3's
    rule (junctions at graph nodes of degree ≥ 3, narrow passages along edges)."""
    from agentd.core.config import ConfigError, load_robot_config
    from agentd.world import MapError, derive_zones, load_map, plot_zones

    try:
        cfg = load_robot_config(kind)
        md = load_map(map_name)
    except (MapError, ConfigError) as exc:
        raise _fail(str(exc)) from None
    zones = derive_zones(md, cfg.footprint.width, cfg.planner.obstacle_margin)
    if plot is not None:
        plot_zones(md, zones, plot)
    if as_json:
        typer.echo(
            json.dumps(
                {
                    "map": md.name,
                    "zones": [{"name": z.name, "kind": z.kind, "polygon": z.polygon.tolist()} for z in zones],
                }
            )
        )
        return
    typer.echo(f"{md.name}: {len(zones)} derived zones")
    for z in zones:
        cx, cy = z.centroid
        typer.echo(f"  {z.name:24s} {z.kind:9s} centre ({cx:.2f}, {cy:.2f}) area {z.area:.1f} m²")
    if plot is not None:
        typer.echo(f"plot written to {plot}")


def _floats(text: str, n: tuple[int, ...], what: str) -> list[float]:
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise _fail(
            f"{what}: expected {' or '.join(map(str, n))} comma-separated numbers, got {text!r}"
        ) from None
    if len(vals) not in n or not all(math.isfinite(v) for v in vals):
        raise _fail(
            f"{what}: expected {' or '.join(map(str, n))} finite comma-separated numbers, got {text!r}"
        )
    return vals


@app.command()
def start(
    config: Annotated[
        str,
        typer.Option(
            "--config",
            "-c",
            help="Robot config: a YAML path (configs/robots/<kind>.yaml) or a bundled kind name.",
        ),
    ],
    robot_id: Annotated[
        str, typer.Option("--id", help="This robot's id, unique in the fleet ([A-Za-z0-9_-], ≤ 64 chars).")
    ],
    start_pose: Annotated[
        str,
        typer.Option("--start", help="Start pose 'x,y,theta' in the map frame (m, m, rad); theta optional."),
    ],
    map_name: Annotated[
        str,
        typer.Option(
            "--map",
            help="Bundled scenario or map name, a .scenario.yaml, or a map folder / .vectormap.txt path.",
        ),
    ],
    goal: Annotated[
        str | None,
        typer.Option(help="Goal 'x,y' in the map frame (m). Without it the robot waits for one on …/goal."),
    ] = None,
    zenoh_cfg: Annotated[
        str | None,
        typer.Option(
            "--zenoh",
            help="Zenoh JSON5 config: a path, or bundled peer-loopback (default), lan-peer, client-router.",
        ),
    ] = None,
    connect: Annotated[
        list[str] | None,
        typer.Option(help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)."),
    ] = None,
    listen: Annotated[
        list[str] | None, typer.Option(help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:0 (repeatable).")
    ] = None,
    fleet: Annotated[
        str, typer.Option(help="Fleet name: robots only see robots of their fleet.")
    ] = "default",
    planner: Annotated[str, typer.Option(help="Planner: 'snupi' or 'only-local'.")] = "snupi",
    overrides: Annotated[
        list[str] | None,
        typer.Option(
            "--set", help="Override any config value, e.g. --set driver.port=/dev/ttyACM1 (validated)."
        ),
    ] = None,
    stale_after: Annotated[
        float,
        typer.Option(help="A neighbour silent this long (s) becomes a static obstacle at its last pose."),
    ] = 0.5,
    forget_after: Annotated[
        float,
        typer.Option(
            help="A neighbour silent this long (s) is forgotten (default 120 s: it may still be there)."
        ),
    ] = 120.0,
    driver_wait: Annotated[
        float, typer.Option(help="Retry opening a driver that is not there yet (port, robot) this long (s).")
    ] = 30.0,
    exit_on_arrival: Annotated[
        bool, typer.Option("--exit-on-arrival", help="Stop (zero velocity, exit 0) once the goal is reached.")
    ] = False,
    log_format: Annotated[
        str, typer.Option(help="Log lines on stderr: 'json' (one object per event) or 'text'.")
    ] = "json",
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Debug log lines too.")] = False,
) -> None:
    """Run the per-robot daemon: gossip pose and velocity over Zenoh, compute σ, plan, drive.

    The loop runs at the config's control_rate_hz (40 Hz default) until SIGINT/SIGTERM.

    SIGINT/SIGTERM send zero velocity to the robot, then the daemon exits.

    Exit status: 0 stopped on request, 1 internal error, 2 bad arguments, config or map,

    3 driver unavailable, 4 driver fault (E-Stop, lease lost), 5 Zenoh session failed.

    New goals arrive on agentd/<fleet>/<id>/goal. See docs/daemon.md.

    Example: agentd start --config jackal --id r0 --start=-5,0,0 --goal 5,0 --map doorway
    """
    import logging

    from agentd.core.config import ConfigError, load_robot_config
    from agentd.core.types import Pose
    from agentd.daemon import DaemonSettings, ExitCode, setup_logging, stop_on_signals

    if log_format not in ("json", "text"):
        raise _fail(f"--log-format: expected 'json' or 'text', got {log_format!r}")
    sp = _floats(start_pose, (2, 3), "--start")
    gp = _floats(goal, (2,), "--goal") if goal is not None else None
    setup_logging(robot_id, log_format, logging.DEBUG if verbose else logging.INFO)
    try:
        from agentd.daemon import Daemon

        cfg = load_robot_config(config, list(overrides or []))
        settings = DaemonSettings(
            robot_id=robot_id,
            config=cfg,
            start=Pose(sp[0], sp[1], sp[2] if len(sp) == 3 else 0.0),
            goal=None if gp is None else (gp[0], gp[1]),
            map=map_name,
            fleet=fleet,
            zenoh=zenoh_cfg,
            listen=tuple(listen) if listen else None,
            connect=tuple(connect) if connect else None,
            planner=planner,
            exit_on_arrival=exit_on_arrival,
            stale_after_s=stale_after,
            forget_after_s=forget_after,
            open_wait_s=driver_wait,
        )
        daemon = Daemon(settings)
    except ConfigError as exc:
        raise _fail(str(exc)) from None
    with stop_on_signals(daemon):
        code = daemon.run()
    raise typer.Exit(int(code) if code is not ExitCode.OK else 0)


@app.command()
def scenario(
    name: Annotated[
        str, typer.Argument(help="Bundled scenario name (see 'agentd maps') or a .scenario.yaml path.")
    ],
    robots: Annotated[
        int | None, typer.Option("--robots", "-n", help="Robots (daemon processes) per trial.")
    ] = None,
    seed: Annotated[
        int, typer.Option("--seed", "-s", help="Seed: the same starts and goals as 'agentd run'.")
    ] = 0,
    trials: Annotated[int, typer.Option("--trials", "-k", help="Trials, run one after another.")] = 1,
    timeout: Annotated[
        float | None, typer.Option(help="Episode time limit in seconds (default: the scenario's).")
    ] = None,
    planner: Annotated[str, typer.Option(help="Planner: 'snupi' or 'only-local'.")] = "snupi",
    kind: Annotated[
        str | None, typer.Option(help="Robot kind(s), comma-separated for a mixed fleet.")
    ] = None,
    speed_policy: Annotated[str | None, typer.Option("--speed-policy", help="How σ limits speed.")] = None,
    overrides: Annotated[
        list[str] | None, typer.Option("--set", help="Override a robot config value for every daemon.")
    ] = None,
    compare: Annotated[
        bool,
        typer.Option(
            "--compare", help="Also simulate the same trials in-process ('agentd run') and show both."
        ),
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the metrics as one JSON object.")] = False,
    logs: Annotated[
        Path | None,
        typer.Option(help="Keep every daemon's log in this folder (default: a temporary folder)."),
    ] = None,
) -> None:
    """Run a scenario for real: one 'agentd start' process per robot (loopback driver), over Zenoh.

    An observer computes the same metrics as 'agentd run' from the gossiped states, in real time.

    Same seed and trial, same starts and goals as 'agentd run'.

    At the end every daemon gets SIGTERM; one still running 10 s later is killed (left_behind: a bug).

    Example: agentd scenario doorway --robots 4 --trials 10 --seed 1 --compare
    """
    from agentd.harness import HarnessError, run_scenario
    from agentd.sim.metrics import aggregate
    from agentd.sim.runner import run_trial

    sc, spec = _run_spec(name, robots, trials, seed, planner, kind, speed_policy, overrides, timeout)
    per: list[dict[str, Any]] = []
    sim: list[dict[str, Any]] = []
    problems: list[str] = []
    for k in range(trials):
        log_dir = None if logs is None else logs / f"trial{k}"
        try:
            res = run_scenario(spec, k, timeout=timeout, log_dir=log_dir, keep_logs=False)
        except HarnessError as exc:
            raise _fail(f"trial {k}: {exc}", 1) from None
        m = dict(res.metrics)
        m["left_behind"] = res.left_behind
        bad = {rid: c for rid, c in res.exit_codes.items() if c not in (0, None)}
        if bad or res.left_behind:
            problems.append(
                f"trial {k}: exit codes {bad}, {res.left_behind} left behind; logs in {res.log_dir}"
            )
        per.append(m)
        if compare:
            sm, _ = run_trial(spec, k)
            sim.append({kk: v for kk, v in sm.items() if not kk.startswith("_")})
        if not as_json:
            typer.echo(
                f"trial {k}: {'ok' if m['success'] else 'FAIL'}  collisions {m['collisions']:.0f}  "
                f"makespan {_fmt(m['makespan_s'])} s  overruns {_fmt(m['overrun_share'])}"
                + (f"   | agentd run: {'ok' if sim[-1]['success'] else 'FAIL'}" if compare else ""),
                err=True,
            )
    agg = aggregate([{kk: v for kk, v in m.items() if kk != "trial"} for m in per])
    out: dict[str, Any] = {
        "scenario": sc.name,
        "robots": spec.robots,
        "trials": trials,
        "seed": seed,
        "planner": planner,
        "mode": "multi-process",
        **agg,
    }
    if compare:
        out["simulated"] = aggregate([{kk: v for kk, v in m.items() if kk != "trial"} for m in sim])
    out["problems"] = problems
    if as_json:
        typer.echo(json.dumps(_jsonable(out)))
    else:
        typer.echo(f"{sc.name}: {spec.robots} daemons × {trials} trials ({planner}, multi-process)")
        extra = ["gossip_ms_p50", "gossip_ms_p99", "decide_ms_p50", "decide_ms_p99", "left_behind"]
        for key in [*METRIC_ORDER, *extra]:
            line = f"  {key:18s} {_fmt(agg.get(key)):>10s}"
            if compare:
                line += f"   agentd run: {_fmt(out['simulated'].get(key))}"
            typer.echo(line)
        for p in problems:
            typer.echo(f"  problem: {p}")
    if problems:
        raise typer.Exit(1)


@app.command()
def bench(
    name: Annotated[str, typer.Argument(help="Bundled scenario name or a .scenario.yaml path.")] = "doorway",
    robots: Annotated[int, typer.Option("--robots", "-n", help="Robots in the episode.")] = 10,
    seed: Annotated[int, typer.Option("--seed", "-s", help="Seed of the trial.")] = 0,
    planner: Annotated[str, typer.Option(help="Planner: 'snupi' or 'only-local'.")] = "snupi",
    time_limit: Annotated[float, typer.Option(help="Simulated seconds at most.")] = 30.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print the figures as one JSON object.")] = False,
) -> None:
    """Time decide() on this machine: one closed-loop simulated episode (every robot decides every
    25 ms), reporting decide() p50/p90/p99/max (ms), agent-steps per second and the load average.

    A quick check that a robot's computer keeps up with 40 Hz (decide p99 well under 25 ms). The
    fuller benchmarks are in benchmarks/ (decide_timing.py, sim_throughput.py, daemon_gossip.py).
    """
    import os
    import time

    import numpy as np

    from agentd.core.config import ConfigError
    from agentd.sim.runner import RunSpec, run_trial
    from agentd.sim.scenario import ScenarioError
    from agentd.world import MapError

    try:
        spec = RunSpec(name, robots, trials=1, seed=seed, planner=planner, time_limit=time_limit)
        load0 = os.getloadavg()
        t0, c0 = time.perf_counter(), time.process_time()
        _, rec = run_trial(spec, 0, keep_record=True)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    except (ScenarioError, MapError, ConfigError, ValueError) as exc:
        raise _fail(str(exc)) from None
    assert rec is not None and rec.decide_ms is not None
    ms = rec.decide_ms[np.isfinite(rec.decide_ms)]
    out = {
        "scenario": name,
        "robots": robots,
        "planner": planner,
        "decide_calls": int(ms.size),
        "decide_ms_p50": float(np.percentile(ms, 50)),
        "decide_ms_p90": float(np.percentile(ms, 90)),
        "decide_ms_p99": float(np.percentile(ms, 99)),
        "decide_ms_max": float(ms.max()),
        "agent_steps_per_s": float(ms.size / wall),
        "cpu_per_wall": float(cpu / wall),
        "simulated_s": float(rec.n_steps * rec.dt),
        "load_avg_before": load0[0],
        "load_avg_after": os.getloadavg()[0],
        "cpus": os.cpu_count(),
    }
    if as_json:
        typer.echo(json.dumps(out))
        return
    typer.echo(f"{name}: {robots} robots, {planner}, {out['simulated_s']:.1f} simulated s, {ms.size} calls")
    for k in ("decide_ms_p50", "decide_ms_p90", "decide_ms_p99", "decide_ms_max", "agent_steps_per_s"):
        typer.echo(f"  {k:18s} {out[k]:10.3f}")
    typer.echo(
        f"  cpu/wall {out['cpu_per_wall']:.2f}, load average {load0[0]:.2f} -> {out['load_avg_after']:.2f}"
    )
    if out["cpu_per_wall"] < 0.9:
        typer.echo("  note: another process took CPU during the run; wall times are inflated")


@app.command("drivers")
def drivers_list(
    as_json: Annotated[bool, typer.Option("--json", help="Print the drivers as one JSON object.")] = False,
) -> None:
    """List the installed robot drivers (entry-point group 'agentd.drivers') with their one-line docs.

    A robot config chooses one by name (driver: {name: loopback})."""
    from agentd.drivers.registry import describe_drivers

    try:
        found = describe_drivers()
    except Exception as exc:  # broken installation metadata
        raise _fail(f"cannot read the installed drivers: {exc}") from None
    if as_json:
        typer.echo(json.dumps({"drivers": found}))
        return
    if not found:
        typer.echo("No drivers installed (entry-point group 'agentd.drivers').")
        return
    typer.echo("Installed drivers:")
    for d in found:
        about = d["doc"] if d["error"] is None else f"UNAVAILABLE: {d['error']}"
        typer.echo(f"  {d['name']:12s} {about}")


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":
    main()
