"""Checked expressions compiled once into closures over a signal table (never `eval`).

A compiled expression is a pure function of the `Signals` of one primitive
activation: the table the episode fills every tick. Windowed functions
(`mean`, `max_over`, `min_over`, `change`, `lowpass`, `holds_for`) keep their
history in `Window` objects that belong to the activation (`Signals.windows`)
and are updated every tick, before conditions are evaluated, so that
short-circuiting `and`/`or` cannot skip a sample. Their history starts when
the primitive starts: `mean` is over the samples so far, and `holds_for` is
false until the condition has held for the whole duration.
"""

from __future__ import annotations

import itertools
import math
import operator
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.runtime.results import FORCE as CONTACT_FORCE

AXIS_INDEX = {"x": 0, "y": 1, "z": 2, "a": 3, "b": 4, "c": 5}

Compiled = Callable[["Signals"], float]

#: stamps of ticks and primitive starts, unique in the process: per-tick caches are keyed by them
STAMPS = itertools.count(1)


#: the measured signals of one activation in one record (task frame axes unless named `world_`): the
#: wrench, the TCP's coordinates and twist, and the task frame as the primitive started (its origin in
#: world (m), rotation and angle reference); the control loop's compiled sensing fills it whole under a
#: fixed frame, the episode under a moving one
SIGNAL_STATE = np.dtype([("task_force", "f8", 6), ("task_pose", "f8", 6), ("task_velocity", "f8", 6),
                         ("world_force", "f8", 6), ("world_twist", "f8", 6), ("task_p", "f8", 3),
                         ("task_r", "f8", (3, 3)), ("angle_ref", "f8", (3, 3))])


class Signals:
    """The values expressions read in one tick of one primitive activation; the episode fills it in place."""

    def __init__(self, learned_axes: tuple[str, ...]):
        self.time = 0.0
        self.net_time = 0.0
        self.steps = 0
        self.state = np.zeros(1, SIGNAL_STATE)
        self.task_force = self.state["task_force"][0]        # measured wrench, task frame axes
        self.task_pose = self.state["task_pose"][0]          # TCP coordinates in the task frame
        self.task_velocity = self.state["task_velocity"][0]  # TCP twist, task frame axes
        self.world_force = self.state["world_force"][0]      # measured wrench, world axes
        self.world_twist = self.state["world_twist"][0]
        self.tcp_p = np.zeros(3)           # TCP in world, this tick
        self.tcp_r = np.eye(3)
        self.frames: dict[str, object] = {}            # name -> Pose (world), captured at primitive start
        self.frame_coords: dict[str, np.ndarray] = {}  # name -> x y z a b c of the frame in world
        #: the TCP's coordinates this tick in each frame the primitive's `pose(frame)` reads, in the order
        #: of `Compiler.pose_frames` (rows of one array the control loop's sensing fills)
        self.frame_poses: list[np.ndarray] = []
        self.action = {axis: 0.0 for axis in learned_axes}
        #: the episode's ground-truth contact statistics (`results.ContactStatistics.values`), shared
        self.contacts = np.zeros(CONTACT_FORCE + 1)
        self.tool_done = True
        self.tool_closed = True
        #: per `TRAJ.SEGMENT` of the skill: [its phase], the episode's (a segment followed by an earlier
        #: primitive keeps it; `done` is a phase of 1)
        self.segments: dict[str, list[float]] = {}
        self.windows: list[Window] = []
        self.stamp = next(STAMPS)          # renewed every tick: keys the per-tick caches


def window_constants(name: str, param: float, dt: float) -> tuple[int, float, float]:
    """A windowed function's samples `n` (window / tick), its low-pass gain per tick and the sign its samples
    are taken with (min_over is max_over of the negated samples)."""
    n = max(1, math.ceil(param / dt - 1e-9))  # at least the window: `holds_for(c, 2.5 ms)` needs 3 ticks
    alpha = dt / (dt + 1.0 / (2.0 * math.pi * param)) if name == "lowpass" else 0.0
    return n, alpha, -1.0 if name == "min_over" else 1.0


class Window:
    """A windowed function's state over the last `n` samples of its argument (n = window / tick).

    Every update is O(1) amortised: `mean` keeps a running sum, `max_over` and
    `min_over` a monotonic queue of (tick, value), `change` a ring buffer
    holding the value n ticks ago.
    """

    def __init__(self, name: str, arg: Compiled, param: float, dt: float):
        self.name = name
        self.arg = arg
        self.n, self.alpha, self.sign = window_constants(name, param, dt)
        self.count = 0
        self.value = False if name == "holds_for" else 0.0
        self.run = 0
        self.sum = 0.0
        self.ring = [0.0] * (self.n + 1) if name in ("mean", "change") else []  # `change` needs n ticks ago
        self.queue: deque[tuple[int, float]] = deque()

    def update(self, s: "Signals") -> None:
        x = self.arg(s)
        name = self.name
        if name == "holds_for":
            self.run = self.run + 1 if x else 0
            self.value = self.run >= self.n
            return
        if name == "lowpass":
            self.value = x if self.count == 0 else self.value + self.alpha * (x - self.value)
            self.count = 1
            return
        tick = self.count
        self.count += 1
        if name == "max_over" or name == "min_over":
            y = self.sign * x
            queue = self.queue
            while queue and queue[-1][1] <= y:
                queue.pop()
            queue.append((tick, y))
            if queue[0][0] <= tick - self.n:
                queue.popleft()
            self.value = self.sign * queue[0][1]
            return
        ring, size = self.ring, self.n + 1
        oldest = ring[(tick + 1) % size]  # the sample n ticks ago (0.0 while the window fills)
        ring[tick % size] = x
        if name == "change":
            self.value = x - (oldest if tick >= self.n else ring[0])
            return
        # mean: a running sum over the last n samples, summed anew while it is not finite (inf - inf would
        # keep it NaN after the sample that made it so has left the window)
        self.sum += x - (oldest if tick >= self.n else 0.0)
        if not math.isfinite(self.sum):
            self.sum = 0.0
            for back in range(min(self.count, self.n)):
                self.sum += ring[(tick - back) % size]
        self.value = self.sum / min(self.count, self.n)


@dataclass(frozen=True)
class WindowSpec:
    """A windowed function as compiled: a fresh `Window` is made from it for every activation."""

    name: str
    arg: Compiled
    param: float
    dt: float

    def start(self) -> Window:
        return Window(self.name, self.arg, self.param, self.dt)


class Compiler:
    """Compiles the expressions of one primitive; its windows are numbered in the order they must update
    (an inner window before the one that reads it)."""

    def __init__(self, dt: float):
        self.dt = dt
        self.windows: list[WindowSpec] = []
        self.pose_frames: list[str] = []   # the frames `pose(frame)` reads, each once

    def compile(self, expr: m.Expr) -> Compiled:
        method = getattr(self, "_" + expr.kind)
        return method(expr)

    def _const(self, e: m.Const):
        value = e.value
        return lambda s: value

    def _sensor(self, e: m.Sensor):
        i = AXIS_INDEX[e.axis]
        if e.frame is None:
            if e.quantity == "pose":
                return lambda s: s.task_pose[i]
            if e.quantity == "velocity":
                return lambda s: s.task_velocity[i]
            return lambda s: s.task_force[i]
        frame = e.frame
        if e.quantity == "pose":
            if frame not in self.pose_frames:
                self.pose_frames.append(frame)
            k = self.pose_frames.index(frame)
            return lambda s: s.frame_poses[k][i]
        source = "world_twist" if e.quantity == "velocity" else "world_force"
        block = 0 if i < 3 else 3
        k = i - block

        def rotated(s):
            r = s.frames[frame].r
            v = getattr(s, source)
            return r[0, k] * v[block] + r[1, k] * v[block + 1] + r[2, k] * v[block + 2]
        return rotated

    def _frame_coord(self, e: m.FrameCoord):
        frame, i = e.frame, AXIS_INDEX[e.axis]
        return lambda s: s.frame_coords[frame][i]

    def _clock(self, e: m.Clock):
        if e.which == "time":
            return lambda s: s.time
        if e.which == "net_time":
            return lambda s: s.net_time
        return lambda s: float(s.steps)

    def _ground_truth(self, e: m.GroundTruth):
        return lambda s: s.contacts[CONTACT_FORCE]

    def _action(self, e: m.Action):
        axis = e.axis
        return lambda s: s.action[axis]

    def _trajectory(self, e: m.TrajState):
        """`TRAJ.SEGMENT.phase` and `.done`: the segment's state in the episode (`Signals.segments`)."""
        key = f"{e.trajectory}.{e.segment}"
        if e.which == "done":
            return lambda s: s.segments[key][0] >= 1.0
        return lambda s: s.segments[key][0]

    def _tool(self, e: m.ToolState):
        if e.which == "done":
            return lambda s: s.tool_done
        return lambda s: s.tool_closed

    def _signal(self, e: m.SignalRef):
        """A named signal is computed once per tick, however often conditions read it."""
        f = self.compile(e.expr)
        memo = [0, 0.0]

        def signal(s):
            if memo[0] != s.stamp:
                memo[1] = f(s)
                memo[0] = s.stamp
            return memo[1]
        return signal

    def _unary(self, e: m.Unary):
        f = self.compile(e.operand)
        if e.op == "-":
            return lambda s: -f(s)
        return lambda s: not f(s)

    def _arith(self, e: m.Arith):
        a, b = self.compile(e.left), self.compile(e.right)
        op = e.op
        if op == "+":
            return lambda s: a(s) + b(s)
        if op == "-":
            return lambda s: a(s) - b(s)
        if op == "*":
            return lambda s: a(s) * b(s)
        return lambda s: _divide(a(s), b(s))

    def _compare(self, e: m.Compare):
        fs = [self.compile(o) for o in e.operands]
        ops = [_COMPARE[op] for op in e.ops]
        if len(ops) == 1:
            a, b, op = fs[0], fs[1], ops[0]
            if e.operands[1].kind == "const":  # the common `signal < 3 N`: one call fewer
                bound = e.operands[1].value
                return lambda s: op(a(s), bound)
            return lambda s: op(a(s), b(s))

        def chain(s):
            left = fs[0](s)
            for op, f in zip(ops, fs[1:]):
                right = f(s)
                if not op(left, right):
                    return False
                left = right
            return True
        return chain

    def _bool(self, e: m.BoolOp):
        a, b = self.compile(e.left), self.compile(e.right)
        if e.op == "and":
            return lambda s: bool(a(s)) and bool(b(s))
        return lambda s: bool(a(s)) or bool(b(s))

    def _func(self, e: m.Func):
        fs = [self.compile(a) for a in e.args]
        name = e.name
        if name in _POINTWISE:
            fn = _POINTWISE[name]
            f0 = fs[0]
            return lambda s: fn(f0(s))
        if name == "min":
            return lambda s: min(f(s) for f in fs)
        if name == "max":
            return lambda s: max(f(s) for f in fs)
        if len(fs) == 2:
            f0, f1 = fs
            return lambda s: math.hypot(f0(s), f1(s))
        if len(fs) == 3:
            f0, f1, f2 = fs
            return lambda s: math.hypot(f0(s), f1(s), f2(s))
        return lambda s: math.hypot(*[f(s) for f in fs])

    def _window(self, e: m.Window):
        arg = self.compile(e.arg)
        k = len(self.windows)
        self.windows.append(WindowSpec(e.name, arg, e.param, self.dt))
        return lambda s: s.windows[k].value


def _divide(a: float, b: float) -> float:
    if b == 0:
        return math.copysign(math.inf, a) if a else 0.0
    return a / b


def _safe(fn):
    def call(x: float) -> float:
        try:
            return fn(x)
        except (ValueError, OverflowError):
            return math.nan
    return call


def _exp(x: float) -> float:
    """exp, infinite where it overflows (as its limit: `exp(f) > 10` stays true as f grows)."""
    try:
        return math.exp(x)
    except OverflowError:
        return math.inf


def _log(x: float) -> float:
    """log, -inf at 0 (its limit), NaN below."""
    return -math.inf if x == 0.0 else math.log(x) if x > 0.0 else math.nan


_POINTWISE = {"abs": abs, "exp": _exp, "log": _log, "sin": _safe(math.sin), "cos": _safe(math.cos),
              "sqrt": _safe(math.sqrt)}
_COMPARE = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge, "==": operator.eq,
            "!=": operator.ne}
