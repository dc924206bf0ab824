"""The stop conditions the sensing runs as programs (`runtime.conditions`) against their closures."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import ROOT

from amp_dsl.pipeline import check_file, check_text
from amp_dsl.runtime.stack_machine import VALUE, WINDOW_COLUMNS, _norm, first_firing, update_windows
from amp_dsl.runtime.expressions import Signals
from amp_dsl.runtime.program import compile_skill, seconds
from amp_dsl.runtime.tick import FRAME_COLUMNS, FRAME_POSE

SKILL_FILES = sorted((ROOT / "skills").rglob("*.mpnet")) + sorted((ROOT / "benchmarks" / "skills").glob("*.mpnet")) \
    + sorted((ROOT / "tests" / "sim_skills").rglob("*.mpnet"))


def _primitives(skill):
    yield from skill.primitives.values()
    for called in skill.calls.values():
        yield from _primitives(called)


def _compiled_primitives():
    for path in SKILL_FILES:
        result = check_file(path)
        if result.ok:
            yield from ((path.stem, p) for p in _primitives(compile_skill(result.model)) if p.stops is not None)


def _random_state(rng, primitive, signals: Signals, special: bool):
    """Signals as the sensing leaves them: the task-frame wrench, pose and twist, the TCP in each `pose(F)`
    frame, the clocks, the tool and the contact force; with `special`, zeros, infinities and NaNs too."""
    def values(n):
        v = rng.normal(0.0, 0.02, n) * rng.choice([1.0, 100.0, 1000.0], n)
        if special:
            picks = rng.random(n)
            v[picks < 0.1] = 0.0
            v[(picks > 0.9) & (picks < 0.95)] = math.inf
            v[picks > 0.97] = math.nan
        return v
    signals.task_force[:], signals.task_pose[:], signals.task_velocity[:] = values(6), values(6), values(6)
    frames = np.zeros((len(primitive.pose_frames), FRAME_COLUMNS))
    for row in frames:
        row[FRAME_POSE] = values(6)
    signals.frame_poses = [row[FRAME_POSE] for row in frames]
    signals.time, signals.net_time = rng.uniform(0.0, 8.0), rng.uniform(0.0, 20.0)
    signals.steps = int(rng.integers(0, 200))
    signals.tool_done, signals.tool_closed = bool(rng.random() < 0.5), bool(rng.random() < 0.5)
    signals.contacts[:] = abs(values(len(signals.contacts)))
    signals.stamp += 1
    return frames


CASES = list(_compiled_primitives())


def test_most_stop_conditions_of_the_projects_skills_are_compiled():
    assert len(CASES) > 80


def _run_both(primitive, rng, special: bool, ticks: int):
    """Per tick of random states: the first condition that fires by the closures (their windows updated as
    the episode updates them) and by the programs, and the windows' values both ways."""
    signals = Signals(())
    signals.windows = [spec.start() for spec in primitive.windows]
    ops, ints, numbers, starts, stack, window_starts, windows = primitive.stops.arrays()
    for _ in range(ticks):
        frames = _random_state(rng, primitive, signals, special)
        state = (signals.task_force, signals.task_pose, signals.task_velocity, frames, signals.time, signals.net_time,
                 float(signals.steps), signals.tool_done, signals.tool_closed, signals.contacts[-1])
        with np.errstate(all="ignore"):  # the closures meet infinities in numpy scalars
            for window in signals.windows:
                window.update(signals)
        update_windows(ops, ints, numbers, window_starts, stack, windows, *state)
        closures = next((k for k, t in enumerate(primitive.transitions) if t.condition(signals)), -1)
        yield (closures, first_firing(ops, ints, numbers, starts, stack, windows, *state),
               [float(w.value) for w in signals.windows], windows[:, VALUE].tolist())


@pytest.mark.parametrize("special", [False, True])
def test_compiled_stop_conditions_fire_as_their_closures_do(special):
    rng = np.random.default_rng(11)
    fired = 0
    for name, primitive in CASES:
        for closures, compiled, _, _ in _run_both(primitive, rng, special, 40):
            assert compiled == closures, (name, primitive.name)
            fired += compiled >= 0
    assert fired > 100  # the states reach the conditions' thresholds


def test_a_compiled_norm_rounds_as_pythons_hypot():
    """`norm` of 1, 3 or more arguments as the square root of the sum of squares rounded differently from
    `math.hypot`, overflowed at 1e297 and lost NaN against infinity: conditions fired on other ticks."""
    rng = np.random.default_rng(3)
    cases = [[math.inf, math.nan, 0.0], [1e-203], [1e297, 0.0, 0.0], [1e-173] * 4, [3.0, 4.0], [-0.0, 0.0]]
    for _ in range(20000):
        n = int(rng.integers(1, 6))
        values = rng.normal(size=n) * 10.0 ** rng.uniform(-290, 300)
        if rng.random() < 0.05:
            values[rng.integers(n)] = rng.choice([math.inf, -math.inf, math.nan, 0.0])
        cases.append(list(values))
    for values in cases:
        compiled, python = _norm(np.array(values, dtype=float), 0, len(values)), math.hypot(*values)
        assert compiled == python or (math.isnan(compiled) and math.isnan(python)), values


WINDOWED = ["mean(force.z, 20 ms) > 3 N", "holds_for(force.z > 15 N, 5 ms)", "max_over(abs(force.x), 4 ms) < 1 N",
            "min_over(pose.z, 3 ms) < -10 mm", "change(pose.x, 2 ms) > 5 mm", "lowpass(force.y, 50 Hz) > 2 N",
            "holds_for(mean(force.z, 2 ms) > 1 N, 3 ms)", "max_over(mean(force.z, 2 ms), 3 ms) > 10 N or "
            "min_over(force.z, 1 ms) > 20 N and change(lowpass(pose.z, 100 Hz), 4 ms) < 0 mm",
            "-1 N < mean(force.z, 3 ms) < 1 N"]  # the middle operand read twice, one window


@pytest.mark.parametrize("special", [False, True])
@pytest.mark.parametrize("condition", WINDOWED)
def test_compiled_windows_keep_the_history_the_closures_keep(condition, special):
    """Every windowed function, nested ones too, over 300 ticks of random samples (with zeros, infinities
    and NaNs): the same value every tick and the same conditions firing."""
    result = check_text(SOURCE.format(condition=condition), "conditions.mpnet")
    assert result.ok, [d.message for d in result.diagnostics]
    primitive = compile_skill(result.model).primitives["p"]
    assert primitive.stops is not None and len(primitive.stops.windows) == len(primitive.windows) > 0
    rng = np.random.default_rng(5)
    for tick, (closures, compiled, python, programs) in enumerate(_run_both(primitive, rng, special, 300)):
        assert compiled == closures, tick
        assert python == pytest.approx(programs, nan_ok=True, rel=0, abs=0), tick


ADAPTIVE = """skill observed {{
    world surface
    limits {{
        force 50 N
        time 10 s
    }}
    start p
    adaptive primitive p {{
        frame world fixed
        x, y: position 0 mm
        z: velocity in [-1, 1] mm/s
        a, b, c: position 0 rad
        until mean(force.z, 20 ms) > 3 N -> success
        timeout 1 s -> success
        learn {{
            observe {observe}
            reward 0
            success time > 0.5 s
        }}
    }}
}}
"""


def test_a_compiled_window_keeps_only_the_history_it_reads():
    """A low-pass keeps no samples (its `n` is its cut-off over the tick, 500 000 at 500 Hz: rows of
    1.5M numbers, copied at every activation, made a primitive that loops to itself five times slower)."""
    result = check_text(SOURCE.format(condition="lowpass(force.z, 500 Hz) > 1 N and holds_for(force.z > 0 N, 2 s)"),
                        "conditions.mpnet")
    assert compile_skill(result.model).primitives["p"].stops.windows.shape == (2, WINDOW_COLUMNS)
    result = check_text(SOURCE.format(condition="mean(force.z, 20 ms) > 1 N or lowpass(force.z, 500 Hz) > 1 N"),
                        "conditions.mpnet")
    assert compile_skill(result.model).primitives["p"].stops.windows.shape == (2, WINDOW_COLUMNS + 3 * 21)


@pytest.mark.parametrize("observe, compiled", [("force.x", True), ("mean(force.x, 10 ms)", False)])
def test_a_window_another_expression_reads_keeps_the_primitives_closures(observe, compiled):
    """A window an observation reads is the episode's to update: the stop conditions then stay closures."""
    result = check_text(ADAPTIVE.format(observe=observe), "observed.mpnet")
    assert result.ok, [d.message for d in result.diagnostics]
    assert (compile_skill(result.model).primitives["p"].stops is not None) == compiled


SOURCE = """skill conditions {{
    world surface
    frame top = object table.top
    limits {{
        force 50 N
        time 10 s
    }}
    defaults {{
        frame top fixed
        x, y, z: position 0 mm
        a, b, c: position 0 rad
    }}
    start p
    primitive p {{
        until {condition} -> success
        timeout 1 s -> success
    }}
}}
"""


@pytest.mark.parametrize("condition, compiled", [
    ("force.z > 2 N and not (pose.x < 1 mm or time >= 0.5 s)", True),
    ("0.5 mm < pose(top).z < 1.5 mm and net.time >= 0.1 s", True),
    ("norm(force.x, force.y, force.z) > 60 N or abs(torque.c) > 1 Nm", True),
    ("min(force.x, force.y) / max(force.z, 1 N) > -2 and tool.done", True),
    ("mean(force.z, 20 ms) > 3 N", True),
    ("holds_for(force.z > 15 N, 50 ms)", True),
    ("force(top).x > 1 N", False),
    ("exp(pose.z / 1 mm) > 2", False),
])
def test_what_the_sensing_computes_is_compiled_and_the_rest_stays_closures(condition, compiled):
    result = check_text(SOURCE.format(condition=condition), "conditions.mpnet")
    assert result.ok, [d.message for d in result.diagnostics]
    assert (compile_skill(result.model).primitives["p"].stops is not None) == compiled


def test_a_named_window_read_by_two_conditions_is_one_and_fires_as_the_closures_do():
    text = SOURCE.format(condition="settled > 3 N -> success\n        until settled < -3 N").replace(
        "    frame top = object table.top\n", "    frame top = object table.top\n    signal settled = mean(force.z, 4 ms)\n")
    result = check_text(text, "conditions.mpnet")
    assert result.ok, [d.message for d in result.diagnostics]
    primitive = compile_skill(result.model).primitives["p"]
    assert len(primitive.stops.windows) == 1 and len(primitive.windows) == 2
    fired = [closures for closures, compiled, _, _ in _run_both(primitive, np.random.default_rng(2), False, 300)
             if closures == compiled]
    assert len(fired) == 300 and {0, 1} <= set(fired)


@pytest.mark.parametrize("condition, first_tick", [
    ("time > 0.7 s", 701), ("time >= 0.7 s", 700), ("time > 700 ms", 701), ("time >= 700 ms", 700),
    ("time > 2.3 s", 2301), ("time >= 2300 ms", 2300), ("time > 0.35 s", 351), ("time >= 1.4 s", 1400),
])
def test_the_clock_is_exact_so_a_time_condition_fires_on_the_tick_it_says(condition, first_tick):
    """`time` is the primitive's ticks times the period, exactly (LANGUAGE.md section 4): 700 * 0.001 is a
    step above 0.7, and `time > 0.7 s` fired at tick 700; `700 ms` in SI is the 0.7 that `0.7 s` is."""
    primitive = compile_skill(check_text(SOURCE.format(condition=condition), "clock.mpnet").model).primitives["p"]
    signals = Signals(())
    fired = []
    for tick in (first_tick - 1, first_tick):
        signals.time = seconds(tick)
        signals.stamp += 1
        fired.append(bool(primitive.transitions[0].condition(signals)))
        if primitive.stops is not None:  # the compiled program of the sensing agrees
            assert bool(_fires_compiled(primitive, signals)) == fired[-1]
    assert fired == [False, True]


def _fires_compiled(primitive, signals):
    programs = primitive.stops
    return first_firing(programs.ops, programs.ints, programs.numbers, programs.starts, programs.stack,
                        np.zeros((0, WINDOW_COLUMNS)), signals.task_force, signals.task_pose, signals.task_velocity,
                        np.zeros((0, FRAME_COLUMNS)), signals.time, signals.net_time, 0.0, True, True, 0.0) == 0
