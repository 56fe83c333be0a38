"""The ``agentd`` command line as a user meets it (DESIGN.md §3 "CLI").

Every command is run as a real process (the console script of the interpreter running the tests,
from a scratch directory), so exit codes, stdout and stderr are exactly what a shell sees.
Simulations stay short: 2 robots, ``--time-limit 5``.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import typer.main

from agentd.cli import app

REPO = Path(__file__).resolve().parents[1]
#: The shared data folder sits beside the clone (``<clone>/../shared``), in CI and in the workspace.
SHARED = REPO.parent / "shared"
AHG2 = SHARED / "data" / "maps" / "amrl" / "AHG2"

BUNDLED = (
    "doorway",
    "doorway-lab",
    "doorway-swap",
    "hallway",
    "intersection",
    "intersection-4way",
    "intersection-lab",
)
METRICS = (
    "success",
    "collisions",
    "deadlock",
    "makespan_s",
    "flow_rate",
    "time_still_s",
    "delta_v",
    "velocity_changes",
    "sigma_agreement",
    "cycle_ms_p50",
    "cycle_ms_p99",
)
#: Wall-clock timings: the only metrics allowed to differ between identical runs.
TIMINGS = ("cycle_ms_p50", "cycle_ms_p99")
SHORT_RUN = ("run", "doorway", "--robots", "2", "--json", "--planner", "only-local", "--time-limit", "5")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def _agentd() -> list[str]:
    """The ``agentd`` console script beside this interpreter, else ``python -m agentd.cli``."""
    script = Path(sys.executable).parent / "agentd"
    if script.is_file():
        return [str(script)]
    found = shutil.which("agentd")
    if found and Path(found).resolve().parent == Path(sys.executable).resolve().parent:
        return [found]
    return [sys.executable, "-m", "agentd.cli"]


def cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "PY_COLORS", "CLICOLOR_FORCE")}
    env.update({"COLUMNS": "200", "TERMINAL_WIDTH": "200", "NO_COLOR": "1", "PYTHONIOENCODING": "utf-8"})
    proc = subprocess.run(
        [*_agentd(), *args],
        cwd=cwd,
        env=env,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        encoding="utf-8",
        timeout=timeout,
    )
    proc.stdout = _ANSI.sub("", proc.stdout)
    proc.stderr = _ANSI.sub("", proc.stderr)
    return proc


def one_json_object(proc: subprocess.CompletedProcess[str]) -> dict[str, Any]:
    """stdout is exactly one JSON object (one line), nothing else."""
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one JSON line on stdout, got {len(lines)}:\n{proc.stdout}"
    obj = json.loads(lines[0])
    assert isinstance(obj, dict)
    return obj


def without_timings(out: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in out.items() if k not in TIMINGS}


# ================================================================================================ help
def _command_paths() -> list[tuple[tuple[str, ...], Any]]:
    """Every command of the app (the root, groups and leaves), found by walking the command tree.

    Duck-typed: recent typer releases vendor their own copy of click, so no isinstance on click's
    classes.
    """
    root = typer.main.get_command(app)
    out: list[tuple[tuple[str, ...], Any]] = []

    def walk(path: tuple[str, ...], cmd: Any) -> None:
        out.append((path, cmd))
        for name, sub in sorted(getattr(cmd, "commands", {}).items()):
            walk((*path, name), sub)

    walk((), root)
    return out


COMMANDS = _command_paths()


def test_the_documented_commands_exist() -> None:
    paths = {" ".join(p) for p, _ in COMMANDS}
    assert {"run", "maps", "maps zones"} <= paths


@pytest.mark.parametrize("path,cmd", COMMANDS, ids=[" ".join(p) or "agentd" for p, _ in COMMANDS])
def test_help_exits_0_and_lists_every_option(path: tuple[str, ...], cmd: Any, tmp_path: Path) -> None:
    proc = cli(*path, "--help", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    assert "Usage:" in text
    options = [
        o
        for p in cmd.params
        if p.param_type_name == "option" and not getattr(p, "hidden", False)
        for o in p.opts
    ]
    assert options, f"'agentd {' '.join(path)}' has no options"
    for opt in [*options, "--help"]:
        if opt.startswith("--"):
            assert opt in text, f"'agentd {' '.join(path)} --help' does not mention {opt}"
    for name in getattr(cmd, "commands", {}):
        assert name in text, f"'agentd {' '.join(path)} --help' does not list the command {name}"


def test_version(tmp_path: Path) -> None:
    from agentd import __version__

    proc = cli("--version", cwd=tmp_path)
    assert proc.returncode == 0
    assert __version__ in proc.stdout


# ================================================================================================= run
@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("cli")


@pytest.fixture(scope="module")
def run_jobs1(scratch: Path) -> dict[str, Any]:
    return one_json_object(cli(*SHORT_RUN, "--trials", "2", "--jobs", "1", cwd=scratch))


def _check_ranges(out: dict[str, Any]) -> None:
    for k in ("success", "deadlock"):
        assert 0.0 <= out[k] <= 1.0, (k, out[k])
    assert out["sigma_agreement"] is None or 0.0 <= out["sigma_agreement"] <= 1.0
    for k in ("collisions", "time_still_s", "delta_v", "velocity_changes", "cycle_ms_p50", "cycle_ms_p99"):
        assert isinstance(out[k], int | float) and math.isfinite(out[k]) and out[k] >= 0.0, (k, out[k])
    # makespan and flow are over successful episodes only: null when none succeeded
    for k in ("makespan_s", "flow_rate"):
        if out["success"] == 0.0:
            assert out[k] is None, (k, out[k])
        else:
            assert out[k] is None or (math.isfinite(out[k]) and out[k] > 0.0), (k, out[k])
    if out["makespan_s"] is not None:
        assert out["makespan_s"] <= 5.0 + 1e-9  # --time-limit 5
    assert out["cycle_ms_p50"] <= out["cycle_ms_p99"]


def test_run_json_has_every_metric_in_range(run_jobs1: dict[str, Any]) -> None:
    missing = [k for k in METRICS if k not in run_jobs1]
    assert not missing, f"missing metric keys: {missing}"
    _check_ranges(run_jobs1)
    assert run_jobs1["scenario"] == "doorway"
    assert run_jobs1["robots"] == 2
    assert run_jobs1["trials"] == 2
    assert run_jobs1["planner"] == "only-local"
    assert run_jobs1["sigma_agreement"] is None  # only-local has no σ


def test_run_jobs_2_matches_jobs_1(run_jobs1: dict[str, Any], scratch: Path) -> None:
    out = one_json_object(cli(*SHORT_RUN, "--trials", "2", "--jobs", "2", cwd=scratch))
    assert without_timings(out) == without_timings(run_jobs1)


def test_run_same_seed_same_result(scratch: Path) -> None:
    args = (*SHORT_RUN, "--trials", "1", "--seed", "7", "--jobs", "1")
    a = one_json_object(cli(*args, cwd=scratch))
    b = one_json_object(cli(*args, cwd=scratch))
    assert a["seed"] == 7
    assert without_timings(a) == without_timings(b)


def test_run_plot_writes_a_png(tmp_path: Path) -> None:
    proc = cli(*SHORT_RUN, "--trials", "1", "--plot", "out.png", cwd=tmp_path)
    out = one_json_object(proc)
    assert set(METRICS) <= set(out)
    png = tmp_path / "out.png"
    assert png.is_file()
    data = png.read_bytes()
    assert data.startswith(PNG_MAGIC)
    assert len(data) > 5_000  # a drawn map, not an empty canvas


def test_run_queue_plot_writes_a_png(tmp_path: Path) -> None:
    proc = cli(*SHORT_RUN, "--trials", "1", "--queue-plot", "q.png", cwd=tmp_path)
    out = one_json_object(proc)
    assert set(METRICS) <= set(out)
    data = (tmp_path / "q.png").read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 5_000


def test_run_text_output_lists_the_metrics(tmp_path: Path) -> None:
    args = [a for a in SHORT_RUN if a != "--json"]
    proc = cli(*args, "--trials", "1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for k in METRICS:
        assert k in proc.stdout


# ============================================================================================== errors
ERRORS = {
    "unknown-scenario": (("run", "no-such-scenario", "--time-limit", "5"), ("no-such-scenario", *BUNDLED)),
    "kind-does-not-fit": (
        ("run", "doorway-lab", "--kind", "jackal", "--robots", "2", "--time-limit", "5"),
        ("doorway-lab", "jackal", "gap", "0.5", "footprint", "0.43"),
    ),
    "unknown-config-key": (
        ("run", "doorway", "--robots", "2", "--time-limit", "5", "--set", "planner.bogus=1"),
        ("planner.bogus", "unknown key"),
    ),
    "unknown-planner": (
        ("run", "doorway", "--robots", "2", "--time-limit", "5", "--planner", "nonsense"),
        ("nonsense", "planner", "snupi", "only-local"),
    ),
    "unknown-speed-policy": (
        ("run", "doorway", "--robots", "2", "--time-limit", "5", "--speed-policy", "nonsense"),
        ("nonsense", "speed_policy", "headway", "inverse-sigma"),
    ),
    "noise-pos-without-noise": (
        ("run", "doorway", "--robots", "2", "--time-limit", "5", "--noise-pos", "0.01"),
        ("--noise-pos", "position noise", "noisy"),
    ),
    "noise-pos-out-of-range": (
        ("run", "doorway", "--robots", "2", "--time-limit", "5", "--sensing", "noisy", "--noise-pos", "-1"),
        ("--noise-pos", "between 0 and 1 m"),
    ),
    "unknown-map": (("maps", "zones", "no-such-map"), ("no-such-map",)),
}


@pytest.fixture(scope="module")
def error_runs(scratch: Path) -> dict[str, subprocess.CompletedProcess[str]]:
    return {name: cli(*args, cwd=scratch) for name, (args, _) in ERRORS.items()}


@pytest.mark.parametrize("case", list(ERRORS))
def test_errors_exit_2_with_a_clear_message(
    case: str, error_runs: dict[str, subprocess.CompletedProcess[str]]
) -> None:
    proc = error_runs[case]
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stdout.strip() == "", "nothing is half-written to stdout on an error"
    assert "Traceback" not in proc.stderr
    msg = proc.stderr.strip()
    assert msg.startswith("agentd: error:"), msg
    for needle in ERRORS[case][1]:
        assert needle in msg, f"{needle!r} not in the error message: {msg!r}"


@pytest.mark.parametrize("case", list(ERRORS))
def test_error_message_is_one_line(
    case: str, error_runs: dict[str, subprocess.CompletedProcess[str]]
) -> None:
    lines = [ln for ln in error_runs[case].stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, lines


# ================================================================================================ maps
def test_maps_lists_every_bundled_scenario(tmp_path: Path) -> None:
    proc = cli("maps", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    listed = {ln.split()[0] for ln in proc.stdout.splitlines() if ln.startswith("  ")}
    assert listed == set(BUNDLED)


def test_maps_json(tmp_path: Path) -> None:
    out = one_json_object(cli("maps", "--json", cwd=tmp_path))
    assert sorted(s["name"] for s in out["scenarios"]) == sorted(BUNDLED)
    assert set(BUNDLED) <= set(out["maps"])
    by_name = {s["name"]: s for s in out["scenarios"]}
    assert by_name["doorway"]["gap_width"] == pytest.approx(1.0)
    assert by_name["doorway-lab"]["gap_width"] == pytest.approx(0.5)
    assert by_name["doorway-lab"]["kinds"] == ["f110"]
    for s in out["scenarios"]:
        assert s["default_robots"] >= 1
        assert s["default_kind"] in ("f110", "jackal", "spot")


@pytest.mark.skipif(
    not AHG2.is_dir() and not os.environ.get("CI"),
    reason=f"shared AMRL maps not found at {AHG2} (CI must provide them)",
)
def test_maps_zones_on_an_amrl_map(tmp_path: Path) -> None:
    assert AHG2.is_dir(), f"CI needs the shared data beside the clone: {AHG2} is missing"
    proc = cli("maps", "zones", str(AHG2), "--plot", "z.png", "--json", cwd=tmp_path)
    out = one_json_object(proc)
    assert out["map"] == "AHG2"
    assert out["zones"], "AHG2 has junctions: some zones must be derived"
    kinds = set()
    for z in out["zones"]:
        assert z["name"] and z["kind"]
        kinds.add(z["kind"])
        poly = z["polygon"]
        assert len(poly) >= 3
        assert all(len(p) == 2 and all(math.isfinite(c) for c in p) for p in poly)
    assert "junction" in kinds
    png = tmp_path / "z.png"
    assert png.is_file() and png.read_bytes().startswith(PNG_MAGIC)


def test_maps_zones_on_a_bundled_map(tmp_path: Path) -> None:
    proc = cli("maps", "zones", "intersection", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "intersection" in proc.stdout
