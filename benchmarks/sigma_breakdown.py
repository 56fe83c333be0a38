"""Where σ agreement is lost: every disagreeing (step, zone) pair of a run, by kind, time and run.

Usage:
    python benchmarks/sigma_breakdown.py doorway --robots 10 --sensing noisy --trials 0-9 [--jobs 2]

For each trial: the pairs counted by ``sigma_agreement`` and those that disagree, split into
*membership* (the robots hold σ over different robots, or a member holds none) and *order* (the
same robots in different orders); how many disagree on who has the *first turn*; at how many
*two robots each hold the first turn* themselves, and at how many two robots each put themselves
*ahead of the other*, at any turn (both would go: what σ exists to prevent; in the other
disagreements some robot waits for one that waits too, or the turns differ where nobody's own
place does); how many fall in the first ``--early`` seconds (the filters are
still converging); and how they bunch into *runs* (consecutive steps, one zone): a run of one or two
steps is a flip at a decision boundary that a robot crossed, a long run is a split that lasted, e.g.
two still robots whose times to the zone differ by about the tie threshold. The totals line pools
the trials. Every figure comes from the simulator's own record (``EpisodeRecord.sigma_views``), the
same data ``sigma_agreement`` is computed from, and is checked against it.
"""

from __future__ import annotations

import argparse
import itertools
from collections import Counter

from agentd.sim.metrics import sigma_disagreements
from agentd.sim.runner import RunSpec, iter_trials
from agentd.sim.simulator import SENSING_NAMES

LONG_RUN = 5  # steps: a run this long or longer is "long"


def _trials(text: str) -> list[int]:
    """``0-9`` or ``1,4,7`` (or both: ``0-3,7``) as a list of trial numbers."""
    out: list[int] = []
    try:
        for part in text.split(","):
            a, _, b = part.partition("-")
            out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    except ValueError:
        raise argparse.ArgumentTypeError(f"trials must look like 0-9 or 1,4,7, not {text!r}") from None
    if not out or min(out) < 0:
        raise argparse.ArgumentTypeError(f"no trials (or a negative one) in {text!r}")
    return out


def _span(trials: list[int]) -> str:
    """``0-9`` for a contiguous range, else ``1,4,7``."""
    if len(trials) > 1 and trials == list(range(trials[0], trials[-1] + 1)):
        return f"{trials[0]}-{trials[-1]}"
    return ",".join(map(str, trials))


def runs(steps_by_zone: dict[str, list[int]]) -> list[list[int]]:
    """The runs of consecutive steps (each a list of steps), zone by zone."""
    out: list[list[int]] = []
    for steps in steps_by_zone.values():
        ordered = sorted(steps)
        for prev, s in itertools.pairwise([None, *ordered]):
            if prev is None or s != prev + 1:
                out.append([])
            out[-1].append(s)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--robots", type=int, required=True)
    ap.add_argument("--sensing", default="noisy", choices=SENSING_NAMES)
    ap.add_argument("--trials", type=_trials, default="0-9", help="trials: 0-9 or 1,4,7")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--kind", default="", help="robot kinds, comma-separated, round-robin (default: Jackal)")
    ap.add_argument("--early", type=float, default=0.5, help="s: the start-up window reported apart")
    ap.add_argument("--jobs", type=int, default=1)
    a = ap.parse_args()
    trials = a.trials
    kinds = tuple(k for k in a.kind.split(",") if k)
    spec = RunSpec(a.scenario, a.robots, trials=max(trials) + 1, seed=a.seed, sensing=a.sensing, kinds=kinds)
    print(f"{a.scenario} {a.robots} robots, --sensing {a.sensing}, seed {a.seed}, trials {_span(trials)}")
    print("| trial | σ agreement | counted | disagreeing | membership | order | first "
          f"{a.early:g} s | first turn differs | two claim the first turn | two each ahead | runs | "
          f"long runs (≥ {LONG_RUN}) | steps in long runs | longest |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    tot: Counter[str] = Counter()
    for m, rec in iter_trials(spec, a.jobs, keep_records=True, only=trials):
        counted, bad = sigma_disagreements(rec.sigma_views, rec.robot_ids)
        agree = m["sigma_agreement"]
        if counted and abs((counted - len(bad)) / counted - agree) > 1e-12:
            raise SystemExit(f"trial {m['trial']}: the count disagrees with sigma_agreement ({agree})")
        by_zone: dict[str, list[int]] = {}
        for d in bad:
            by_zone.setdefault(d.zone, []).append(d.step)
        found = runs(by_zone)
        lens = [len(r) for r in found]
        long = [n for n in lens if n >= LONG_RUN]
        early_step = a.early / rec.dt
        row = Counter(
            counted=counted,
            bad=len(bad),
            membership=sum(d.kind == "membership" for d in bad),
            order=sum(d.kind == "order" for d in bad),
            early=sum(d.step * rec.dt < a.early for d in bad),
            first=sum(d.first_differs for d in bad),
            two_first=sum(len(d.claim_first) > 1 for d in bad),
            each_ahead=sum(bool(d.both_ahead) for d in bad),
            runs=len(lens),
            long=len(long),
            in_long=sum(long),
            short_late=sum(1 for r in found if len(r) < LONG_RUN for st in r if st >= early_step),
        )
        tot.update(row)
        tot["longest"] = max(tot["longest"], max(lens, default=0))
        ag = "–" if agree is None else f"{agree:.4f}"
        print(f"| {m['trial']} | {ag} | {row['counted']} | {row['bad']} | {row['membership']} | "
              f"{row['order']} | {row['early']} | {row['first']} | {row['two_first']} | "
              f"{row['each_ahead']} | {row['runs']} | {row['long']} | {row['in_long']} | "
              f"{max(lens, default=0)} |")
    pooled = 1 - tot["bad"] / tot["counted"] if tot["counted"] else float("nan")
    print(f"| all | {pooled:.4f} | {tot['counted']} | {tot['bad']} | {tot['membership']} | {tot['order']} | "
          f"{tot['early']} | {tot['first']} | {tot['two_first']} | {tot['each_ahead']} | {tot['runs']} | "
          f"{tot['long']} | {tot['in_long']} | {tot['longest']} |")
    if tot["counted"]:
        print(
            f"\npooled σ agreement {pooled:.4f}; without the first {a.early:g} s "
            f"{1 - (tot['bad'] - tot['early']) / tot['counted']:.4f}; the short runs (< {LONG_RUN} steps) "
            f"after the first {a.early:g} s alone cost {tot['short_late'] / tot['counted']:.4f}; "
            f"agreement on the first turn {1 - tot['first'] / tot['counted']:.4f}, two robots holding "
            f"the first turn at {tot['two_first']} of {tot['counted']} pairs, two each ahead of the other "
            f"at {tot['each_ahead']}"
        )


if __name__ == "__main__":
    main()
