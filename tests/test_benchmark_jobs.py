"""The benchmarks' training jobs: an interrupted training stops the benchmark instead of standing in a row."""

from __future__ import annotations

import sys

import pytest
from conftest import ROOT

from amp_dsl.rl.train import train

sys.path.insert(0, str(ROOT / "benchmarks"))
from backends import finished, run_jobs  # noqa: E402


def test_an_interrupted_training_stops_the_benchmark_with_one_line(tmp_path):
    def interrupt(done, total, success, reward):
        raise KeyboardInterrupt

    result = train(ROOT / "skills" / "han_modular.mpnet", "insert", episodes=3, out=tmp_path, progress=interrupt)
    assert result.interrupted and result.policy is None  # nothing learned, no policy to evaluate
    with pytest.raises(SystemExit) as stop:
        run_jobs(finished, [(result,)], "sequential")
    assert str(stop.value) == "interrupted: `insert` stopped after 1 training episode; no results were written"
    whole = train(ROOT / "skills" / "han_modular.mpnet", "insert", episodes=1, out=tmp_path / "whole")
    assert finished(whole) is whole


def test_the_extraction_reports_the_papers_contrasts_from_what_the_sweeps_kept():
    """Shares per fifth of the steps (not of the episodes: short episodes crowd the end), and the actions'
    share at a bound and mean norm, with the length over the angles where every episode extracted."""
    from extraction import action_contrast, per_fifth

    curve = [[0.0, 40, False]] * 5 + [[0.0, 10, True]] * 80  # 200 steps of failures, then 800 of successes
    assert per_fifth(curve) == [0.0, 1.0, 1.0, 1.0, 1.0]
    cases = [{"successes": 10, "episodes": 10, "mean_length": 12.0, "actions": [[1.0, 0.0], [0.6, 0.8]]},
             {"successes": 9, "episodes": 10, "mean_length": 30.0, "actions": [[0.3, 0.4], [-0.995, 0.0]]}]
    full, bound, norm = action_contrast(cases)
    assert full == 12.0 and bound == 0.5 and abs(norm - (1.0 + 1.0 + 0.5 + 0.995) / 4) < 1e-12
    assert action_contrast([{"successes": 10, "episodes": 10, "mean_length": None, "actions": []}]) == (None, None, None)
