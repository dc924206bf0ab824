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
