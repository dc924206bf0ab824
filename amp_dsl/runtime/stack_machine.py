"""The small stack machine the control loop's sensing runs stop conditions and windows on (`tick.sense`).

Its programs are compiled from checked expressions by `conditions.compile_stops`:
instruction k is `ops[k]` with operands `ints[k]`, `numbers[k]`; a program
pushes what it reads (the task-frame wrench, pose and velocity, the TCP's
pose in a frame, the clocks, the tool, the ground-truth contact force, a
window's value) and combines the top of the stack. A window's history is a
row of a table (`WINDOW_COLUMNS`), sampled every tick as
`expressions.Window.update` samples it.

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

from numba import njit

(CONST, FORCE, POSE, VELOCITY, FRAME_POSE, TIME, NET_TIME, STEPS, TOOL_DONE, TOOL_CLOSED, TRUTH, WINDOW, NEG, NOT,
 ADD, SUB, MUL, DIV, LT, LE, GT, GE, EQ, NE, AND, OR, ABS, MIN, MAX, NORM) = range(30)

#: the kinds of compiled windows, by `expressions.Window`'s names, and their numbers
WINDOW_KINDS = ("mean", "max_over", "min_over", "change", "lowpass", "holds_for")
MEAN, MAX_OVER, MIN_OVER, CHANGE, LOWPASS, HOLDS_FOR = range(6)
#: a window's row: its kind, samples, gain and sign (`expressions.window_constants`), its state (samples
#: taken, value, run of true samples, running sum, the head and length of its monotonic queue), then its
#: ring of samples, the queue's ticks and the queue's values, `capacity` columns each
KIND, SAMPLES, ALPHA, SIGN, COUNT, VALUE, RUN, SUM, HEAD, LENGTH = range(10)
WINDOW_COLUMNS = 10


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
    if not math.isfinite(w[SUM]):
        w[SUM] = 0.0
        for back in range(min(tick + 1, n)):
            w[SUM] += w[WINDOW_COLUMNS + (tick - back) % size]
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
