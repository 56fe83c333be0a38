"""``agentd.sim.runner.iter_trials``: a chosen subset of trials, in the order asked, each as if run alone."""

from __future__ import annotations

import pytest

from agentd.sim.runner import RunSpec, iter_trials, run_trial


def test_only_the_chosen_trials_run_in_the_order_given_and_match_a_lone_run() -> None:
    spec = RunSpec("doorway", 2, trials=3, seed=1)
    got = list(iter_trials(spec, jobs=1, keep_records=True, only=[2, 0]))
    assert [m["trial"] for m, _ in got] == [2, 0]
    assert all(rec is not None for _, rec in got)
    keys = ("success", "collisions", "makespan_s", "time_still_s", "velocity_changes", "sigma_agreement")
    for m, _ in got:  # the same episode as run alone (cycle times are wall-clock, not compared)
        alone, _ = run_trial(spec, m["trial"])
        assert {k: m[k] for k in keys} == {k: alone[k] for k in keys}
    assert [m["trial"] for m, _ in iter_trials(spec, jobs=1)] == [0, 1, 2]


def test_a_trial_outside_the_spec_is_refused() -> None:
    with pytest.raises(ValueError, match=r"trials \[3\] are outside 0..2"):
        next(iter_trials(RunSpec("doorway", 2, trials=3, seed=1), jobs=1, only=[0, 3]))
