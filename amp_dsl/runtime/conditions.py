"""A primitive's stop conditions compiled for the control loop's sensing (`tick.sense`), never `eval`.

Evaluated as Python closures (`expressions.Compiler`), a primitive's stop
conditions were the largest part of a tick's own work after the PyBullet
calls (docs/results.md, "Control loop speed"). Where every condition of a
primitive reads only what the sensing computes (the wrench, pose and
velocity in the task frame, the TCP's pose in the frames `pose(F)` reads,
the clocks, the tool and the ground-truth contact force), each is
flattened here into a postfix program over those values, and the sensing
runs the programs in the order of the transitions in the same compiled
call. Windowed functions whose only readers are stop conditions are
compiled too: each window's argument is a program of its own, and its
history a row of a table (`WINDOW_COLUMNS`) updated every tick as
`expressions.Window` updates, before the conditions run. A primitive with
anything else (a window another expression reads, a wrench or twist in
another frame, `F.x`, `action`, a trajectory's phase, `exp`, `log`, `sin`,
`cos`, `sqrt`) or a moving frame keeps the closures; both give the same
results (a test compares them on random states and histories).

The programs compute what the closures do: conditions are pure, so `and`,
`or` and chained comparisons may evaluate all their operands; `/` by zero
is `expressions._divide`'s; a value is true where it is not 0 (NaN
included, as Python's `bool`); `min`/`max` keep the first of equal or
unordered values; `norm` is CPython's `math.hypot`, step for step (`_norm`),
but for subnormal arguments. Where two NaNs of opposite sign are added, the
sign of the sum can differ from the closures' (IEEE leaves it open, and
CPython's own choice changes once it specialises its float addition); a
condition sees it only by dividing by zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np
from numba import njit

from amp_dsl.lang import model as m
from amp_dsl.runtime.expressions import AXIS_INDEX, window_constants

(CONST, FORCE, POSE, VELOCITY, FRAME_POSE, TIME, NET_TIME, STEPS, TOOL_DONE, TOOL_CLOSED, TRUTH, WINDOW, NEG, NOT,
 ADD, SUB, MUL, DIV, LT, LE, GT, GE, EQ, NE, AND, OR, ABS, MIN, MAX, NORM) = range(30)

#: the kinds of compiled windows, in `expressions.Window`'s names
WINDOW_KINDS = ("mean", "max_over", "min_over", "change", "lowpass", "holds_for")
MEAN, MAX_OVER, MIN_OVER, CHANGE, LOWPASS, HOLDS_FOR = range(6)
#: a window's row: its kind, samples, gain and sign (`expressions.window_constants`), its state (samples
#: taken, value, run of true samples, running sum, the head and length of its monotonic queue), then its
#: ring of samples, the queue's ticks and the queue's values, `capacity` columns each
KIND, SAMPLES, ALPHA, SIGN, COUNT, VALUE, RUN, SUM, HEAD, LENGTH = range(10)
WINDOW_COLUMNS = 10

_SENSORS = {"force": FORCE, "torque": FORCE, "pose": POSE, "velocity": VELOCITY}
_CLOCKS = {"time": TIME, "net_time": NET_TIME, "steps": STEPS}
_ARITH = {"+": ADD, "-": SUB, "*": MUL, "/": DIV}
_COMPARE = {"<": LT, "<=": LE, ">": GT, ">=": GE, "==": EQ, "!=": NE}
_FUNCTIONS = {"min": MIN, "max": MAX, "norm": NORM}


@dataclass(frozen=True)
class StopPrograms:
    """The programs of a primitive's stop conditions and of its windows' arguments, concatenated:
    instruction k is `ops[k]` with its integer and number operands `ints[k]`, `numbers[k]`; condition j runs
    `starts[j]` to `starts[j + 1]`, window i's argument `window_starts[i]` to `window_starts[i + 1]`;
    `stack` is room for the deepest; `windows` the windows' rows as they start (`WINDOW_COLUMNS`)."""

    ops: np.ndarray
    ints: np.ndarray
    numbers: np.ndarray
    starts: np.ndarray
    stack: np.ndarray
    window_starts: np.ndarray
    windows: np.ndarray

    def arrays(self) -> tuple:
        """The arrays the sensing takes, with a fresh copy of the windows: each activation has its own
        history."""
        return self.ops, self.ints, self.numbers, self.starts, self.stack, self.window_starts, self.windows.copy()


#: the programs of a primitive whose stop conditions stay closures: none to run
NO_PROGRAMS = StopPrograms(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(1, np.int64),
                           np.zeros(1), np.zeros(1, np.int64), np.zeros((0, WINDOW_COLUMNS)))


class _Unsupported(Exception):
    pass


@dataclass
class _Windows:
    """The windows met while emitting, numbered in the order they must update (an inner window before the
    one that reads it): each as (kind, its samples, gain and sign, its argument's program, its depth). A
    window read twice (the middle of `a < mean(x, T) < b`, a named signal in two conditions) is one."""

    dt: float
    allowed: bool
    found: list = field(default_factory=list)
    index: dict = field(default_factory=dict)  # id of a window's expression -> its number


def compile_stops(conditions: Sequence[m.Expr], pose_frames: Sequence[str], dt: float,
                  windows: bool = True) -> Optional[StopPrograms]:
    """The programs of `conditions` (the checked expressions of a primitive's transitions, in order), whose
    `pose(F)` reads row k of the sensing's frames for `pose_frames[k]`, sampled every `dt` seconds; None if
    one reads what the sensing does not compute, or a window while `windows` is false (another expression
    of the primitive reads windows, which then stay `expressions.Window`s, updated in order)."""
    code: list[tuple[int, int, float]] = []
    starts = [0]
    deepest = 1
    found = _Windows(dt, windows)
    try:
        for condition in conditions:
            deepest = max(deepest, _emit(condition, code, tuple(pose_frames), found))
            starts.append(len(code))
    except _Unsupported:
        return None
    window_starts = [len(code)]
    for *_, program, depth in found.found:
        code += program
        window_starts.append(len(code))
        deepest = max(deepest, depth)
    # the samples a window keeps: `mean` and `change` a ring, `max_over` and `min_over` a queue (`lowpass`
    # and `holds_for` none; a low-pass's `n` is its cut-off over the tick, no count of samples)
    capacity = max((n + 1 for kind, n, *_ in found.found if kind in (MEAN, CHANGE, MAX_OVER, MIN_OVER)), default=0)
    table = np.zeros((len(found.found), WINDOW_COLUMNS + 3 * capacity))
    for row, (kind, n, alpha, sign, _, _) in zip(table, found.found):
        row[KIND], row[SAMPLES], row[ALPHA], row[SIGN] = kind, n, alpha, sign
    return StopPrograms(np.array([c[0] for c in code], dtype=np.int64), np.array([c[1] for c in code], dtype=np.int64),
                        np.array([c[2] for c in code], dtype=float), np.array(starts, dtype=np.int64),
                        np.zeros(deepest), np.array(window_starts, dtype=np.int64), table)


def _emit(e: m.Expr, code: list, frames: tuple, windows: _Windows) -> int:
    """Append `e`'s program to `code` (a window's argument to its own, in `windows`); returns the stack depth
    it needs."""
    kind = e.kind
    if kind == "window":
        if not windows.allowed:
            raise _Unsupported
        if id(e) not in windows.index:
            argument: list = []
            depth = _emit(e.arg, argument, frames, windows)
            windows.found.append((WINDOW_KINDS.index(e.name), *window_constants(e.name, e.param, windows.dt),
                                  argument, depth))
            windows.index[id(e)] = len(windows.found) - 1
        code.append((WINDOW, windows.index[id(e)], 0.0))
        return 1
    if kind == "const":
        code.append((CONST, 0, float(e.value)))
        return 1
    if kind == "sensor":
        i = AXIS_INDEX[e.axis]
        if e.frame is None:
            code.append((_SENSORS[e.quantity], i, 0.0))
        elif e.quantity == "pose":
            code.append((FRAME_POSE, frames.index(e.frame) * 6 + i, 0.0))
        else:
            raise _Unsupported
        return 1
    if kind == "clock":
        code.append((_CLOCKS[e.which], 0, 0.0))
        return 1
    if kind == "tool":
        code.append((TOOL_DONE if e.which == "done" else TOOL_CLOSED, 0, 0.0))
        return 1
    if kind == "ground_truth":
        code.append((TRUTH, 0, 0.0))
        return 1
    if kind == "signal":
        return _emit(e.expr, code, frames, windows)
    if kind == "unary":
        depth = _emit(e.operand, code, frames, windows)
        code.append((NEG if e.op == "-" else NOT, 0, 0.0))
        return depth
    if kind in ("arith", "bool"):
        left = _emit(e.left, code, frames, windows)
        right = _emit(e.right, code, frames, windows)
        code.append((_ARITH[e.op] if kind == "arith" else AND if e.op == "and" else OR, 0, 0.0))
        return max(left, right + 1)
    if kind == "compare":  # a < b < c: (a < b) and (b < c), each middle operand read twice
        depth = 0
        for k, op in enumerate(e.ops):
            depth = max(depth, (1 if k else 0) + _emit(e.operands[k], code, frames, windows),
                        (2 if k else 1) + _emit(e.operands[k + 1], code, frames, windows))
            code.append((_COMPARE[op], 0, 0.0))
            if k:
                code.append((AND, 0, 0.0))
        return depth
    if kind == "func" and (e.name in _FUNCTIONS or e.name == "abs"):
        depth = max(k + _emit(a, code, frames, windows) for k, a in enumerate(e.args))
        code.append((ABS, 0, 0.0) if e.name == "abs" else (_FUNCTIONS[e.name], len(e.args), 0.0))
        return depth
    raise _Unsupported


@njit(cache=True)
def first_firing(ops, ints, numbers, starts, stack, windows, force, pose, velocity, frames, time, net_time, steps,
                 tool_done, tool_closed, truth) -> int:
    """The index of the first condition that holds, or -1. `force`, `pose`, `velocity`: the task-frame
    signals; `frames[k, 21:27]`: the TCP's coordinates in the k-th frame `pose(F)` reads (`tick.sense`);
    `windows`: the windows' rows, updated this tick (`update_windows`)."""
    for j in range(starts.shape[0] - 1):
        if _evaluate(ops, ints, numbers, starts[j], starts[j + 1], stack, windows, force, pose, velocity, frames,
                     time, net_time, steps, tool_done, tool_closed, truth) != 0.0:
            return j
    return -1


@njit(cache=True)
def update_windows(ops, ints, numbers, window_starts, stack, windows, force, pose, velocity, frames, time, net_time,
                   steps, tool_done, tool_closed, truth) -> None:
    """Every window's sample of this tick, in order (an inner window before the one that reads it), as
    `expressions.Window.update` takes it."""
    for i in range(windows.shape[0]):
        x = _evaluate(ops, ints, numbers, window_starts[i], window_starts[i + 1], stack, windows, force, pose,
                      velocity, frames, time, net_time, steps, tool_done, tool_closed, truth)
        _sample(windows[i], x)


@njit(cache=True)
def _sample(w, x) -> None:
    """`expressions.Window.update` on the row `w`: the same operations in the same order."""
    kind, n = int(w[KIND]), int(w[SAMPLES])
    if kind == HOLDS_FOR:
        w[RUN] = w[RUN] + 1.0 if x != 0.0 else 0.0
        w[VALUE] = 1.0 if w[RUN] >= n else 0.0
        return
    if kind == LOWPASS:
        w[VALUE] = x if w[COUNT] == 0.0 else w[VALUE] + w[ALPHA] * (x - w[VALUE])
        w[COUNT] = 1.0
        return
    tick = int(w[COUNT])
    w[COUNT] += 1.0
    size = n + 1
    capacity = (w.shape[0] - WINDOW_COLUMNS) // 3
    if kind == MAX_OVER or kind == MIN_OVER:
        ticks, values = WINDOW_COLUMNS + capacity, WINDOW_COLUMNS + 2 * capacity
        y = w[SIGN] * x
        head, length = int(w[HEAD]), int(w[LENGTH])
        while length > 0 and w[values + (head + length - 1) % size] <= y:
            length -= 1
        w[ticks + (head + length) % size] = tick
        w[values + (head + length) % size] = y
        length += 1
        if w[ticks + head] <= tick - n:
            head = (head + 1) % size
            length -= 1
        w[HEAD], w[LENGTH] = head, length
        w[VALUE] = w[SIGN] * w[values + head]
        return
    oldest = w[WINDOW_COLUMNS + (tick + 1) % size]  # the sample n ticks ago (0.0 while the window fills)
    w[WINDOW_COLUMNS + tick % size] = x
    if kind == CHANGE:
        w[VALUE] = x - (oldest if tick >= n else w[WINDOW_COLUMNS])
        return
    w[SUM] += x - (oldest if tick >= n else 0.0)
    w[VALUE] = w[SUM] / min(tick + 1, n)


@njit(cache=True)
def _evaluate(ops, ints, numbers, begin, end, stack, windows, force, pose, velocity, frames, time, net_time, steps,
              tool_done, tool_closed, truth) -> float:
    """The value of the program from instruction `begin` to `end` (a value is true where it is not 0)."""
    top = 0
    for k in range(begin, end):
        op = ops[k]
        if op <= WINDOW:
            if op == CONST:
                v = numbers[k]
            elif op == FORCE:
                v = force[ints[k]]
            elif op == POSE:
                v = pose[ints[k]]
            elif op == VELOCITY:
                v = velocity[ints[k]]
            elif op == FRAME_POSE:
                v = frames[ints[k] // 6, 21 + ints[k] % 6]
            elif op == TIME:
                v = time
            elif op == NET_TIME:
                v = net_time
            elif op == STEPS:
                v = steps
            elif op == TOOL_DONE:
                v = 1.0 if tool_done else 0.0
            elif op == TOOL_CLOSED:
                v = 1.0 if tool_closed else 0.0
            elif op == TRUTH:
                v = truth
            else:
                v = windows[ints[k], VALUE]
            stack[top] = v
            top += 1
        elif op == NEG:
            stack[top - 1] = -stack[top - 1]
        elif op == NOT:
            stack[top - 1] = 0.0 if stack[top - 1] != 0.0 else 1.0
        elif op == ABS:
            stack[top - 1] = abs(stack[top - 1])
        elif op >= MIN:
            n = ints[k]
            top -= n
            v = stack[top]
            if op == NORM:
                v = _norm(stack, top, n)
            else:
                for i in range(top + 1, top + n):
                    if (stack[i] < v) if op == MIN else (stack[i] > v):
                        v = stack[i]
            stack[top] = v
            top += 1
        else:
            top -= 1
            a, b = stack[top - 1], stack[top]
            stack[top - 1] = _binary(op, a, b)
    return stack[0]


@njit(cache=True)
def _binary(op, a, b) -> float:
    if op == ADD:
        return a + b
    if op == SUB:
        return a - b
    if op == MUL:
        return a * b
    if op == DIV:  # `expressions._divide`
        if b == 0.0:
            return math.copysign(math.inf, a) if a != 0.0 else 0.0
        return a / b
    if op == AND:
        return 1.0 if (a != 0.0 and b != 0.0) else 0.0
    if op == OR:
        return 1.0 if (a != 0.0 or b != 0.0) else 0.0
    if op == LT:
        truth = a < b
    elif op == LE:
        truth = a <= b
    elif op == GT:
        truth = a > b
    elif op == GE:
        truth = a >= b
    elif op == EQ:
        truth = a == b
    else:
        truth = a != b
    return 1.0 if truth else 0.0


#: Dekker's splitting constant, 2^27 + 1
_SPLIT = 134217729.0
_SMALLEST_NORMAL = 2.2250738585072014e-308


@njit(cache=True)
def _norm(values, start, n) -> float:
    """`math.hypot(*values[start:start + n])` as CPython 3.11 computes it (its `vector_norm`: the squares
    summed without loss, then a differential correction), so that a compiled `norm` rounds as the closure's:
    the same result on every finite, infinite and NaN argument but subnormal ones."""
    largest = 0.0
    nan = False
    for i in range(start, start + n):
        v = abs(values[i])
        nan = nan or v != v
        if v > largest:
            largest = v
    if math.isinf(largest):
        return largest
    if nan:
        return math.nan
    if largest == 0.0 or n <= 1:
        return largest
    shift = 1.0
    if largest < _SMALLEST_NORMAL:
        shift = _SMALLEST_NORMAL  # subnormals made normal first
        largest /= shift
    exponent = math.frexp(largest)[1]
    scale = math.ldexp(1.0, -exponent)
    total, low_squares, low_sums = 1.0, 0.0, 0.0
    for i in range(start, start + n):
        x = abs(values[i]) / shift * scale
        square, square_low = _product(x, x)
        summed = total + square
        low_sums += (total - summed) + square
        total = summed
        low_squares += square_low
    h = math.sqrt(total - 1.0 + (low_squares + low_sums))
    square, square_low = _product(-h, h)
    summed = total + square
    low_sums += (total - summed) + square
    total = summed
    low_squares += square_low
    h += (total - 1.0 + (low_squares + low_sums)) / (2.0 * h)
    return h / scale * shift


@njit(cache=True)
def _product(x, y):
    """x * y and its rounding error (Dekker)."""
    t = x * _SPLIT
    x_high = t - (t - x)
    x_low = x - x_high
    t = y * _SPLIT
    y_high = t - (t - y)
    y_low = y - y_high
    z = x * y
    return z, ((x_high * y_high - z) + x_high * y_low + x_low * y_high) + x_low * y_low
