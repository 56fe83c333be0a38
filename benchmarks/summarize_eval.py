"""Turn the JSON files written by ``eval_matrix.sh`` into Markdown tables (stdout).

Usage: python benchmarks/summarize_eval.py [benchmarks/results/eval]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from agentd.sim.metrics import METRIC_NAMES

COLUMNS = tuple(n for n in METRIC_NAMES if n != "overrun_share")


#: columns shown to more places: sigma_agreement is judged against 0.999 and 0.99
PLACES = {"sigma_agreement": 4}


def fmt(v: object, places: int | None = None) -> str:
    if v is None:
        return "–"
    if isinstance(v, float) and places is not None:
        return f"{v:.{places}f}"
    if isinstance(v, float):
        return f"{v:.2f}" if abs(v) >= 0.01 or v == 0 else f"{v:.3f}"
    return str(v)


def main(folder: str = "benchmarks/results/eval") -> None:
    rows = []
    for p in sorted(Path(folder).glob("*.json")):
        d = json.loads(p.read_text())
        rows.append((p.stem, d))
    print("| run | N | trials | " + " | ".join(COLUMNS) + " |")
    print("|---|---|---|" + "---|" * len(COLUMNS))
    for name, d in rows:
        print(
            f"| {name} | {d['robots']} | {d.get('episodes', d.get('trials'))} | "
            + " | ".join(fmt(d.get(c), PLACES.get(c)) for c in COLUMNS)
            + " |"
        )


if __name__ == "__main__":
    main(*sys.argv[1:])
