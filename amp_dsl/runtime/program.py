"""A checked skill compiled for running: immutable, with every expression compiled once and every call resolved.

The state of a run (signals, windows, set-points, the call stack) lives in
`episode`; what is here is shared by every episode and never changes. A
used skill is compiled once per checked model object: the checker gives
each `use` with its own params its own model, so two uses with different
params are two compiled skills, while identical uses (a diamond of shared
sub-skills) share one. Activations never share state either way: each
primitive start gets fresh signals and windows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.lang.checker.trajectories import read_demonstration
from amp_dsl.lang.worlds import CONTROL_RATE_HZ
from amp_dsl.runtime.conditions import StopPrograms, compile_stops
from amp_dsl.runtime.control import DEFAULT_STIFFNESS, FOLLOW, FORCE, MOTION, VELOCITY
from amp_dsl.runtime.expressions import AXIS_INDEX, Compiled, Compiler, WindowSpec
from amp_dsl.runtime.frames import BUILTIN, FrameResolver
from amp_dsl.runtime.movement import Demonstration

DT = 1.0 / CONTROL_RATE_HZ
AXES = "xyzabc"


def seconds(ticks: int) -> float:
    """`ticks` control ticks in seconds, as the decimal they are (one rounding: 700 ticks are the double
    nearest 0.7, which `0.7 s` and `700 ms` are too; 700 * DT is one step above it, so `time > 0.7 s`
    fired a tick early)."""
    return ticks / CONTROL_RATE_HZ


@dataclass(frozen=True)
class Transition:
    condition: Compiled
    target: str
    reason: Optional[str]
    text: str
    line: int


@dataclass(frozen=True)
class LearnedAxis:
    """A learned axis: the policy's output in [-1, 1] mapped affinely onto [low, high] (SI) of `kind`."""

    index: int
    kind: str          # position | velocity | force | step
    low: float
    high: float
    residual: bool

    def value(self, action: float) -> float:
        return self.low + (action + 1.0) * 0.5 * (self.high - self.low)


@dataclass(frozen=True)
class Learning:
    """An adaptive primitive's learning, compiled with the primitive (so its windows update with the others)."""

    model: m.Learn
    axes: tuple[LearnedAxis, ...]
    observe: tuple[Compiled, ...]
    reward: Compiled
    terminal: dict[str, Compiled]          # success / failure / end -> terminal reward
    success: Optional[Compiled]
    ticks_per_decision: int


@dataclass(frozen=True)
class CompiledPrimitive:
    model: m.Primitive
    transitions: tuple[Transition, ...]
    windows: tuple[WindowSpec, ...]
    modes: np.ndarray                      # controller mode per axis: MOTION, FORCE or VELOCITY
    stiffness: np.ndarray
    speeds: np.ndarray                     # the skill's `speed` per axis (m/s, rad/s), NaN where not given
    setpoints: tuple[Optional[Compiled], ...]  # per axis: the base set-point (None for learned and `step` axes)
    learning: Optional[Learning]
    pose_frames: tuple[str, ...] = ()      # the frames its expressions read the TCP's pose in (`Signals.frame_poses`)
    #: its stop conditions as programs the sensing runs (`conditions.compile_stops`), None where they stay closures
    stops: Optional[StopPrograms] = None

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def offset_reach(self) -> np.ndarray:
        """Per axis, how far a learned position offset of a velocity axis's moving target may move it at one
        decision (m, rad): the lead the target may keep although no force holds it."""
        reach = np.zeros(6)
        for axis in self.learning.axes if self.learning is not None else ():
            if axis.residual and axis.kind == "position" and self.modes[axis.index] == VELOCITY:
                reach[axis.index] = axis.high - axis.low
        return reach


@dataclass(frozen=True)
class CompiledSkill:
    model: m.Skill
    frames: FrameResolver
    frame_names: tuple[str, ...]           # declared and built-in frames, captured at every primitive start
    learned_axes: tuple[str, ...]          # learned axes of the skill's adaptive primitives (for `action.AXIS`)
    primitives: dict[str, CompiledPrimitive]
    calls: dict[str, "CompiledSkill"]      # call state -> the skill it runs
    #: trajectory -> its demonstration and the poses (x y z qx qy qz qw) of the objects it was recorded with
    demonstrations: dict[str, tuple[Demonstration, dict[str, tuple[float, ...]]]] = field(default_factory=dict)

    def find(self, qualified: str) -> CompiledPrimitive:
        """The primitive named `call.call.primitive` below this skill."""
        *calls, name = qualified.split(".")
        skill = self
        for call in calls:
            skill = skill.calls[call]
        return skill.primitives[name]


def compile_skill(skill: m.Skill) -> CompiledSkill:
    """Compile a checked skill and, once each, every skill it uses."""
    return _Builder().skill(skill)


class _Builder:
    def __init__(self):
        self.done: dict[int, CompiledSkill] = {}

    def skill(self, skill: m.Skill) -> CompiledSkill:
        key = id(skill)
        if key not in self.done:
            calls = {name: self.skill(used) for name, used in skill.uses.items()}
            primitives = {name: _primitive(state) for name, state in skill.states.items()
                          if isinstance(state, m.Primitive)}
            learned = sorted({a for p in primitives.values() for a in p.model.learned_axes}, key=AXES.index)
            self.done[key] = CompiledSkill(skill, FrameResolver(skill.frames), (*skill.frames, *BUILTIN),
                                           tuple(learned), primitives, calls, _demonstrations(skill))
        return self.done[key]


def _demonstrations(skill: m.Skill) -> dict[str, tuple[Demonstration, dict[str, tuple[float, ...]]]]:
    """The skill's demonstration files, read (the checker has validated them)."""
    folder = Path(skill.file).parent
    out = {}
    for name, trajectory in skill.trajectories.items():
        rows, objects = read_demonstration(folder / trajectory.path)
        out[name] = (Demonstration.from_rows(rows), objects)
    return out


_MODES = {"force": FORCE, "velocity": VELOCITY, "follow": FOLLOW}


def _primitive(prim: m.Primitive) -> CompiledPrimitive:
    compiler = Compiler(DT)
    transitions = tuple(Transition(compiler.compile(t.condition.expr), t.target, t.reason, t.condition.text,
                                   t.span.line) for t in prim.transitions)
    windows_of_transitions = len(compiler.windows)  # the stops compile their windows if no other expression reads one
    modes = np.array([_MODES.get(prim.axes[a].mode, MOTION) for a in AXES])
    stiffness = DEFAULT_STIFFNESS.copy()
    for axis, value in prim.stiffness.items():
        stiffness[AXIS_INDEX[axis]] = value
    speeds = np.full(6, np.nan)
    for axis, value in prim.speed.items():
        speeds[AXIS_INDEX[axis]] = value
    setpoints = tuple(compiler.compile(prim.axes[a].value.expr) if prim.axes[a].value is not None else None
                      for a in AXES)
    learning = _learning(prim, compiler) if prim.learn is not None else None
    stops = compile_stops([t.condition.expr for t in prim.transitions], compiler.pose_frames, DT,
                          windows=len(compiler.windows) == windows_of_transitions)
    return CompiledPrimitive(prim, transitions, tuple(compiler.windows), modes, stiffness, speeds, setpoints,
                             learning, tuple(compiler.pose_frames), stops)


def _learning(prim: m.Primitive, compiler: Compiler) -> Learning:
    learn = prim.learn
    axes = tuple(LearnedAxis(AXIS_INDEX[a], cmd.learned_mode, cmd.low, cmd.high, cmd.residual)
                 for a, cmd in prim.axes.items() if cmd.learned)
    terminal = {event: compiler.compile(expr.expr) for event in ("success", "failure", "end")
                if (expr := getattr(learn, f"reward_{event}")) is not None}
    return Learning(learn, axes, tuple(compiler.compile(e.expr) for e in learn.observe),
                    compiler.compile(learn.reward.expr), terminal,
                    compiler.compile(learn.success.expr) if learn.success is not None else None,
                    max(1, int(round(CONTROL_RATE_HZ / learn.rate))))


def learned_columns(program: CompiledSkill) -> list[str]:
    """Every learned axis of the net, for the trace's `action_<axis>` columns."""
    axes: set[str] = set()
    seen: set[int] = set()

    def visit(skill: CompiledSkill) -> None:
        if id(skill) not in seen:
            seen.add(id(skill))
            axes.update(skill.learned_axes)
            for sub in skill.calls.values():
                visit(sub)
    visit(program)
    return sorted(axes, key=AXES.index)
