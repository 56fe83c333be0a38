"""How long a car's path search takes inside decide(): every plan_car_path call of some doorway-lab
trials, timed (wall clock), with how many found a path.

Usage: python benchmarks/carpath_timing.py [--trials 10] [--seed 1] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

import agentd.manoeuvre as manoeuvre
from agentd.sim.runner import RunSpec, run_trial


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    times: list[float] = []
    found: list[bool] = []
    search = manoeuvre.plan_car_path

    def timed(*a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        path = search(*a, **k)
        times.append((time.perf_counter() - t0) * 1e3)
        found.append(path is not None)
        return path

    manoeuvre.plan_car_path = timed  # the module-level name decide() calls through
    spec = RunSpec("doorway-lab", 3, trials=args.trials, seed=args.seed)
    for k in range(args.trials):
        run_trial(spec, k)
    t = np.array(times)
    f = np.array(found)
    pct = dict(
        zip(("p50", "p90", "p99", "max"), np.percentile(t, [50, 90, 99, 100]).round(1).tolist(), strict=True)
    )
    out = {
        "scenario": "doorway-lab",
        "trials": args.trials,
        "seed": args.seed,
        "searches": int(t.size),
        "found_share": round(float(f.mean()), 3),
        "ms": pct,
        "ms_found_p50": round(float(np.median(t[f])), 1) if f.any() else None,
        "ms_failed_p50": round(float(np.median(t[~f])), 1) if (~f).any() else None,
    }
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
