"""The stop conditions the sensing runs as programs (`runtime.conditions`) against their closures."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import ROOT

from amp_dsl.pipeline import check_file, check_text
from amp_dsl.runtime.conditions import _norm, first_firing
from amp_dsl.runtime.expressions import Signals
from amp_dsl.runtime.program import compile_skill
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


@pytest.mark.parametrize("special", [False, True])
def test_compiled_stop_conditions_fire_as_their_closures_do(special):
    rng = np.random.default_rng(11)
    fired = 0
    for name, primitive in CASES:
        signals = Signals(())
        programs = primitive.stops
        for _ in range(40):
            frames = _random_state(rng, primitive, signals, special)
            closures = next((k for k, t in enumerate(primitive.transitions) if t.condition(signals)), -1)
            compiled = first_firing(*programs.arrays(), signals.task_force, signals.task_pose, signals.task_velocity,
                                    frames, signals.time, signals.net_time, float(signals.steps), signals.tool_done,
                                    signals.tool_closed, signals.contacts[-1])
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
    ("mean(force.z, 20 ms) > 3 N", False),
    ("holds_for(force.z > 15 N, 50 ms)", False),
    ("force(top).x > 1 N", False),
    ("exp(pose.z / 1 mm) > 2", False),
])
def test_what_the_sensing_computes_is_compiled_and_the_rest_stays_closures(condition, compiled):
    result = check_text(SOURCE.format(condition=condition), "conditions.mpnet")
    assert result.ok, [d.message for d in result.diagnostics]
    assert (compile_skill(result.model).primitives["p"].stops is not None) == compiled
