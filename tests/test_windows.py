"""Windowed functions against their definitions: the O(1) updates give what a full window would."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amp_dsl.lang.units import to_si
from amp_dsl.runtime.expressions import _POINTWISE, Window

DT = 1e-3


def reference(name: str, samples: list[float], n: int, k: int) -> float:
    """The function's value after sample k, from the samples themselves."""
    recent = samples[max(0, k - n + 1): k + 1]
    if name == "mean":
        return sum(recent) / len(recent)
    if name == "max_over":
        return max(recent)
    if name == "min_over":
        return min(recent)
    return samples[k] - samples[k - n if k >= n else 0]  # change: now minus n ticks ago (or the first sample)


@pytest.mark.parametrize("name", ["mean", "max_over", "min_over", "change"])
@settings(max_examples=60, deadline=None)
@given(samples=st.lists(st.floats(-100, 100), min_size=1, max_size=80), ticks=st.integers(1, 12))
def test_window_matches_its_definition(name, samples, ticks):
    values = iter(samples)
    window = Window(name, lambda s: next(values), ticks * DT, DT)
    for k in range(len(samples)):
        window.update(None)
        assert math.isclose(window.value, reference(name, samples, ticks, k), rel_tol=1e-9, abs_tol=1e-9)


def test_holds_for_needs_the_whole_duration_and_restarts_when_broken():
    pattern = [True] * 4 + [False] + [True] * 6
    values = iter(pattern)
    window = Window("holds_for", lambda s: next(values), 5 * DT, DT)
    seen = []
    for _ in pattern:
        window.update(None)
        seen.append(window.value)
    assert seen == [False] * 9 + [True] * 2


def test_lowpass_settles_on_a_step_with_its_time_constant():
    window = Window("lowpass", lambda s: 1.0, 10.0, DT)  # 10 Hz: time constant 15.9 ms
    trace = []
    for _ in range(200):
        window.update(None)
        trace.append(window.value)
    assert trace[0] == 1.0  # starts at the first sample
    values = iter([0.0] + [1.0] * 200)
    window = Window("lowpass", lambda s: next(values), 10.0, DT)
    trace = []
    for _ in range(201):
        window.update(None)
        trace.append(window.value)
    tau = 1.0 / (2 * math.pi * 10.0)
    assert abs(trace[16] - (1 - math.exp(-16 * DT / tau))) < 0.02
    assert np.isclose(trace[-1], 1.0, atol=1e-4)


def test_a_mean_is_whole_again_once_a_sample_that_is_not_finite_has_left_its_window():
    values = iter([5.0, math.inf, 5.0, 5.0, 7.0, math.nan, 3.0, 3.0])
    window = Window("mean", lambda s: next(values), 2 * DT, DT)
    seen = []
    for _ in range(8):
        window.update(None)
        seen.append(window.value)
    assert seen[:4] == [5.0, math.inf, math.inf, 5.0] and seen[4] == 6.0
    assert math.isnan(seen[5]) and math.isnan(seen[6]) and seen[7] == 3.0


@pytest.mark.parametrize("duration_ms, ticks", [(2.0, 2), (2.4, 3), (2.5, 3), (3.0, 3), (3.5, 4), (4.5, 5)])
def test_a_window_between_two_ticks_holds_at_least_its_duration(duration_ms, ticks):
    """`holds_for(c, 2.5 ms)` is true once c has held 2.5 ms: after 3 ticks (rounded half to even it took 2)."""
    window = Window("holds_for", lambda s: True, to_si(duration_ms, "ms"), DT)
    seen = []
    for _ in range(6):
        window.update(None)
        seen.append(window.value)
    assert seen.index(True) + 1 == ticks


def test_exp_and_log_go_to_their_limits_so_a_condition_stays_true_as_its_signal_grows():
    assert _POINTWISE["exp"](800.0) == math.inf and _POINTWISE["exp"](-800.0) == 0.0
    assert _POINTWISE["log"](0.0) == -math.inf and _POINTWISE["log"](1e-300) < -690
    assert math.isnan(_POINTWISE["log"](-1.0)) and math.isnan(_POINTWISE["sqrt"](-1.0))
