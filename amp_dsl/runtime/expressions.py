"""Checked expressions compiled once into closures over a per-tick signal table (never `eval`).

Windowed functions (`mean`, `max_over`, `min_over`, `change`, `lowpass`,
`holds_for`) keep their history in ring buffers that are updated every tick,
before conditions are evaluated, so that short-circuiting `and`/`or` cannot
skip a sample. Their history starts when the primitive starts: `mean` is
over the samples so far, and `holds_for` is false until the condition has
held for the whole duration.
"""

from __future__ import annotations

import math
import operator
from collections import deque
from typing import Callable

import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.transforms import to_abc

AXIS_INDEX = {"x": 0, "y": 1, "z": 2, "a": 3, "b": 4, "c": 5}

Compiled = Callable[["Signals"], float]


class Signals:
    """The values expressions read in one tick; the interpreter fills it in place."""

    def __init__(self, frames: list[str], learned_axes: list[str]):
        self.time = 0.0
        self.net_time = 0.0
        self.steps = 0
        self.task_force = np.zeros(6)      # measured wrench, task frame axes
        self.task_pose = np.zeros(6)       # TCP coordinates in the task frame
        self.task_velocity = np.zeros(6)   # TCP twist, task frame axes
        self.world_force = np.zeros(6)     # measured wrench, world axes
        self.world_twist = np.zeros(6)
        self.tcp = None                    # Pose of the TCP (world)
        self.tcp_xyz = (0.0, 0.0, 0.0)     # its position as floats
        self.frames: dict[str, object] = {}        # name -> Pose (world), captured at primitive start
        self.frame_refs: dict[str, np.ndarray] = {}  # name -> angle reference C
        self.frame_coords: dict[str, np.ndarray] = {}  # name -> x y z a b c of the frame in world
        self.frame_axes: dict[str, tuple] = {}  # name -> (axes as rows, origin), floats for fast reads
        self.action = {axis: 0.0 for axis in learned_axes}
        self.tool_done = True
        self.tool_closed = True
        self.trajectories: dict[tuple[str, str], tuple[float, bool]] = {}
        self.task_r = np.eye(3)               # task frame axes and angle reference, set per primitive
        self.angle_ref = np.eye(3)
        self._angles_tick = -1
        self.tick_id = 0                   # advanced every tick and primitive start: keys per-tick caches

    def task_angles(self) -> np.ndarray:
        """a b c of the TCP in the task frame, computed on first use in a tick (most ticks need none)."""
        if self._angles_tick != self.tick_id:
            self.task_pose[3:] = to_abc(self.task_r.T @ self.tcp.r @ self.angle_ref.T)
            self._angles_tick = self.tick_id
        return self.task_pose[3:]


class Window:
    """A windowed function's state over the last `n` samples of its argument (n = window / tick).

    Every update is O(1) amortised: `mean` keeps a running sum, `max_over` and
    `min_over` a monotonic queue of (tick, value), `change` a ring buffer
    holding the value n ticks ago.
    """

    def __init__(self, name: str, arg: Compiled, param: float, dt: float):
        self.name = name
        self.arg = arg
        self.n = max(1, int(round(param / dt)))
        self.alpha = dt / (dt + 1.0 / (2.0 * math.pi * param)) if name == "lowpass" else 0.0
        self.sign = -1.0 if name == "min_over" else 1.0  # min_over is max_over of the negated samples
        self.reset()

    def reset(self) -> None:
        self.count = 0
        self.value = False if self.name == "holds_for" else 0.0
        self.run = 0
        self.sum = 0.0
        self.ring = [0.0] * (self.n + 1)  # one more than the window: `change` needs the value n ticks ago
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
        # mean: a running sum over the last n samples
        self.sum += x - (oldest if tick >= self.n else 0.0)
        self.value = self.sum / min(self.count, self.n)


class Compiler:
    """Compiles expressions of one skill; windows are collected per owner (a primitive) for updating."""

    def __init__(self, signals: Signals, dt: float):
        self.signals = signals
        self.dt = dt
        self.windows: list[Window] = []

    def compile(self, expr: m.Expr) -> Compiled:
        method = getattr(self, "_" + expr.kind)
        return method(expr)

    def _const(self, e: m.Const):
        value = e.value
        return lambda s: value

    def _sensor(self, e: m.Sensor):
        i = AXIS_INDEX[e.axis]
        if e.frame is None:
            if e.quantity == "pose" and i >= 3:
                return lambda s: s.task_angles()[i - 3]
            array = {"force": self.signals.task_force, "torque": self.signals.task_force,
                     "pose": self.signals.task_pose, "velocity": self.signals.task_velocity}[e.quantity]
            return lambda s: array[i]
        frame = e.frame
        if e.quantity == "pose" and i < 3:
            def position(s):
                rows, (ox, oy, oz) = s.frame_axes[frame]
                x, y, z = s.tcp_xyz
                r = rows[i]
                return r[0] * (x - ox) + r[1] * (y - oy) + r[2] * (z - oz)
            return position
        if e.quantity == "pose":
            return lambda s: _pose_in(s, frame)[i]
        if e.quantity == "velocity":
            return lambda s: _rotate_into(s.frames[frame].r, s.world_twist)[i]
        return lambda s: _rotate_into(s.frames[frame].r, s.world_force)[i]

    def _frame_coord(self, e: m.FrameCoord):
        frame, i = e.frame, AXIS_INDEX[e.axis]
        return lambda s: s.frame_coords[frame][i]

    def _clock(self, e: m.Clock):
        if e.which == "time":
            return lambda s: s.time
        if e.which == "net_time":
            return lambda s: s.net_time
        return lambda s: float(s.steps)

    def _action(self, e: m.Action):
        axis = e.axis
        return lambda s: s.action[axis]

    def _tool(self, e: m.ToolState):
        if e.which == "done":
            return lambda s: s.tool_done
        return lambda s: s.tool_closed

    def _trajectory(self, e: m.TrajState):
        key, index = (e.trajectory, e.segment), (0 if e.which == "phase" else 1)
        return lambda s: s.trajectories[key][index]

    def _signal(self, e: m.SignalRef):
        """A named signal is computed once per tick, however often conditions read it."""
        f = self.compile(e.expr)
        memo = [-1, 0.0]

        def signal(s):
            if memo[0] != s.tick_id:
                memo[1] = f(s)
                memo[0] = s.tick_id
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
        if name in ("abs", "exp", "log", "sin", "cos", "sqrt"):
            fn = {"abs": abs, "exp": _safe(math.exp), "log": _safe(math.log), "sin": math.sin, "cos": math.cos,
                  "sqrt": _safe(math.sqrt)}[name]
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
        window = Window(e.name, self.compile(e.arg), e.param, self.dt)
        self.windows.append(window)
        return lambda s: window.value


def _pose_in(s: Signals, frame: str) -> np.ndarray:
    from amp_dsl.runtime.control import HybridController
    f = s.frames[frame]
    return HybridController.coordinates(s.tcp.p, s.tcp.r, f.r, f.p, s.frame_refs[frame])


def _rotate_into(r: np.ndarray, six: np.ndarray) -> np.ndarray:
    return np.concatenate((r.T @ six[:3], r.T @ six[3:]))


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


_COMPARE = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge, "==": operator.eq,
            "!=": operator.ne}
