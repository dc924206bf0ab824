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
history a row of a table updated every tick as `expressions.Window`
updates, before the conditions run. A primitive with
anything else (a window another expression reads, a wrench or twist in
another frame, `F.x`, `action`, a trajectory's phase, `exp`, `log`, `sin`,
`cos`, `sqrt`) or a moving frame keeps the closures; both give the same
results (a test compares them on random states and histories).

The machine that runs the programs is `stack_machine`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.runtime.expressions import AXIS_INDEX, window_constants
from amp_dsl.runtime.stack_machine import (ABS, ADD, ALPHA, AND, CHANGE, CONST, DIV, EQ, FORCE, FRAME_POSE, GE, GT,
                                           KIND, LE, LT, MAX, MAX_OVER, MEAN, MIN, MIN_OVER, MUL, NE, NEG, NET_TIME,
                                           NORM, NOT, OR, POSE, SAMPLES, SIGN, STEPS, SUB, TIME, TOOL_CLOSED,
                                           TOOL_DONE, TRUTH, VELOCITY, WINDOW, WINDOW_COLUMNS, WINDOW_KINDS)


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
