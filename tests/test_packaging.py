"""A built wheel carries everything a user needs (DESIGN.md §2 "Packaging").

The wheel is built from a copy of the source tree (so a stale ``build/`` folder in the checkout
cannot leak into it), installed with ``--no-deps`` into a fresh venv, and run from a scratch
directory. The venv reaches the already-installed dependencies (numpy, scipy, ...) through a
``.pth`` file that lists this interpreter's site-packages folders; it is written only *after* the
wheel is installed, and it adds those folders to ``sys.path`` without executing their ``.pth``
files, so an editable install of agentd in them (its import hook) stays inactive. The tests then
check that ``agentd`` and its bundled data are imported from the venv, never from the checkout.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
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
BUNDLED = (
    "doorway",
    "doorway-lab",
    "doorway-swap",
    "hallway",
    "intersection",
    "intersection-4way",
    "intersection-lab",
)
#: Not part of the source a wheel is built from.
_IGNORE = shutil.ignore_patterns(
    ".git",
    ".venv*",
    "venv",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    "*.pyc",
    ".pytest_cache",
    ".ruff_cache",
    ".hypothesis",
    ".benchmarks",
    "out",
    "*.png",
)

pytestmark = pytest.mark.slow


def _run(cmd: list[str], cwd: Path, timeout: float = 900) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PYTHONNOUSERSITE"] = "1"
    proc = subprocess.run(
        cmd,
        cwd=cwd,
        env=env,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, (
        f"{' '.join(cmd)} failed ({proc.returncode})\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"
    )
    return proc


def _dependency_dirs() -> list[str]:
    """This interpreter's site-packages folders (where the dependencies are installed)."""
    out = []
    for p in sys.path:
        path = Path(p)
        if path.name in ("site-packages", "dist-packages") and path.is_dir() and str(path) not in out:
            out.append(str(path))
    return out


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    shutil.copytree(REPO, src, ignore=_IGNORE, symlinks=True)
    outdir = base / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--wheel-dir", str(outdir), str(src)], cwd=base)
    wheels = sorted(outdir.glob("agentd-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


@pytest.fixture(scope="module")
def venv(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("venv") / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(root)], cwd=root.parent)
    python = root / "bin" / "python"
    # this interpreter's pip installs into the venv (pip >= 22.3); nothing else is on its path yet
    pip = [sys.executable, "-m", "pip", "--python", str(python)]
    _run([*pip, "install", "--no-deps", "--no-index", str(wheel)], cwd=root.parent)
    purelib = _run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=root.parent
    ).stdout.strip()
    (Path(purelib) / "_agentd_test_dependencies.pth").write_text("\n".join(_dependency_dirs()) + "\n")
    return root


def test_wheel_contents(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        dist_info = next(n.split("/")[0] for n in names if n.split("/")[0].endswith(".dist-info"))
        top_level = zf.read(f"{dist_info}/top_level.txt").decode().split()
        entry_points = zf.read(f"{dist_info}/entry_points.txt").decode()
    for name in BUNDLED:
        for suffix in (".vectormap.txt", ".navigation.json", ".scenario.yaml"):
            assert f"agentd/data/maps/{name}/{name}{suffix}" in names
    for kind in ("f110", "jackal", "spot"):
        assert f"agentd/data/configs/robots/{kind}.yaml" in names
    assert "agentd/drivers/__init__.py" in names
    # drivers/ ships only as agentd.drivers: no generic top-level `drivers` (or maps/configs) package
    tops = {n.split("/")[0] for n in names}
    assert tops == {"agentd", dist_info}, tops
    assert top_level == ["agentd"]
    assert not any(n.startswith(("drivers/", "maps/", "configs/", "tests/", "tools/")) for n in names)
    assert "agentd = agentd.cli:main" in entry_points


def test_installed_package_is_the_wheel_not_the_checkout(venv: Path, tmp_path: Path) -> None:
    probe = (
        "import json, importlib.metadata as md, agentd, agentd.resources as r\n"
        "d = md.distribution('agentd')\n"
        "eps = md.entry_points(group='agentd.drivers')\n"
        "for ep in eps: ep.load()\n"  # every advertised driver must import
        "print(json.dumps({'file': agentd.__file__, 'maps': str(r.bundled_map_dir()),\n"
        "  'configs': str(r.bundled_config_dir()), 'dist': str(d.locate_file('')),\n"
        "  'drivers': sorted(ep.name for ep in eps)}))\n"
    )
    out = json.loads(_run([str(venv / "bin" / "python"), "-c", probe], cwd=tmp_path).stdout)
    root = venv.resolve()
    for key in ("file", "maps", "configs", "dist"):
        p = Path(out[key]).resolve()
        assert p.is_relative_to(root), f"{key} = {p} is not inside the venv {root}"
        assert not p.is_relative_to(REPO), f"{key} = {p} comes from the checkout"
    assert (Path(out["maps"]) / "doorway" / "doorway.scenario.yaml").is_file()
    assert (Path(out["configs"]) / "robots" / "jackal.yaml").is_file()


def test_console_script_runs_a_bundled_scenario_from_elsewhere(venv: Path, tmp_path: Path) -> None:
    agentd = venv / "bin" / "agentd"
    assert agentd.is_file()
    cmd = [str(agentd), "run", "doorway", "--robots", "2", "--trials", "1", "--json"]
    cmd += ["--planner", "only-local", "--time-limit", "5"]
    proc = _run(cmd, cwd=tmp_path)
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stdout
    out = json.loads(lines[0])
    missing = [k for k in METRICS if k not in out]
    assert not missing, f"missing metric keys: {missing}"
    assert out["scenario"] == "doorway" and out["robots"] == 2
    assert 0.0 <= out["success"] <= 1.0
    maps = json.loads(_run([str(agentd), "maps", "--json"], cwd=tmp_path).stdout)
    assert sorted(s["name"] for s in maps["scenarios"]) == sorted(BUNDLED)
