"""The net as a state machine: start (E012), reachability and stop-condition warnings (W100-W105)."""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING, Optional

from amp_dsl.lang import model as m
from amp_dsl.lang import nodes as n
from amp_dsl.lang.diagnostics import did_you_mean
from amp_dsl.lang.worlds import CONTROL_RATE_HZ

if TYPE_CHECKING:
    from amp_dsl.lang.checker.skill import SkillChecker


def check_start(ck: "SkillChecker") -> None:
    starts = [i for i in ck.skill.items if isinstance(i, n.StartDecl)]
    if not starts:
        ck.r.report("E012", ck.skill.span, f"skill `{ck.skill.name.name}` has no `start` line; "
                    "add `start NAME` naming the first primitive")
        return
    name = starts[0].name
    if name.name not in ck.state_names:
        ck.r.report("E012", name.span, f"`start {name.name}` must name a primitive or call"
                    + did_you_mean(name.name, ck.state_names))
        return
    ck.start = name.name


def _successors(item) -> list[str]:
    """Targets as written, so reachability holds even where a state has errors."""
    if isinstance(item, n.CallState):
        targets = {b.outcome: b.target for b in item.branches}
        return [_target_name(targets.get(o), o) for o in ("success", "failure")]
    return [_target_name(t.target, "failure") for t in item.items if isinstance(t, n.Transition)]


def _target_name(target, default: str) -> str:
    if target is None:
        return default
    return target.name if target.kind == "state" else target.kind


def check_reachability(ck: "SkillChecker") -> None:
    """W100 for states the start never reaches, W103 when `success` is out of reach."""
    if ck.start is None:
        return
    items = {i.name.name: i for i in ck.skill.items if isinstance(i, (n.Primitive, n.CallState))}
    reached, todo = {ck.start}, [ck.start]
    while todo:
        item = items.get(todo.pop())
        if item is None:
            continue
        for nxt in _successors(item):
            if nxt not in reached:
                reached.add(nxt)
                todo.append(nxt)
    for item in ck.skill.items:
        if isinstance(item, (n.Primitive, n.CallState)) and item.name.name not in reached:
            ck.r.report("W100", item.span, f"`{item.name.name}` is never reached from `start {ck.start}`", about=())
    if "success" not in reached:
        start = next(i for i in ck.skill.items if isinstance(i, n.StartDecl))
        ck.r.report("W103", start.span, f"no path leads from `{ck.start}` to `success`; "
                    "every run of this net ends in failure")


def _time_bound(node: n.Expr):
    """The constant Q of a `time >= Q` / `time > Q` condition (or an `or` alternative), else None."""
    if isinstance(node, n.Logic) and node.op == "or":
        return _time_bound(node.left) or _time_bound(node.right)
    if (isinstance(node, n.Compare) and len(node.ops) == 1 and node.ops[0] in (">", ">=")
            and isinstance(node.operands[0], n.Name) and node.operands[0].parts == ("time",)):
        return node.operands[1]
    return None


def check_stop_conditions(ck: "SkillChecker") -> None:
    """W101 (none), W102 (no time bound), W104 (a condition that cannot fire)."""
    for prim in (i for i in ck.skill.items if isinstance(i, n.Primitive)):
        transitions = [i for i in prim.items if isinstance(i, n.Transition)]
        if not transitions:
            ck.r.report("W101", prim.span, f"primitive `{prim.name.name}` has no stop condition and never ends; "
                        "add `until COND -> TARGET` or `timeout Q -> TARGET`", about=())
            continue
        if not any(t.kind == "timeout" or _time_bound(t.condition) is not None for t in transitions):
            ck.r.report("W102", prim.span, f"primitive `{prim.name.name}` has no time bound and may wait forever; "
                        "add e.g. `timeout 5 s -> failure`", about=())
        _unreachable_conditions(ck, prim, transitions)


def _unreachable_conditions(ck, prim: n.Primitive, transitions: list[n.Transition]) -> None:
    seen: dict[str, int] = {}
    earliest_timeout = None  # (seconds, line, where its bound is written)
    blocked_by = None  # (line, where the condition that always holds is written)
    ticks = [_timeout_seconds(ck, prim, priority, t) for priority, t in enumerate(transitions)]
    for priority, t in enumerate(transitions):
        info = ck.transition_infos.get((prim.name.name, priority), (None, None))[1]
        key = ck.transitions_text(t)
        seconds = ticks[priority]
        # a later time bound that holds on an earlier tick (`timeout 0.7 s` after `until time > 0.7 s`)
        sooner = next((later for k, later in enumerate(transitions[priority + 1:], priority + 1)
                       if seconds is not None and ticks[k] is not None and ticks[k] < seconds), None)
        if blocked_by is not None:
            ck.r.report("W104", t.condition.span, f"this condition can never fire: the condition on line "
                        f"{blocked_by[0]} always holds first", about=(blocked_by[1],))
        elif key in seen:
            ck.r.report("W104", t.condition.span, f"this condition can never fire: the same condition on line "
                        f"{seen[key]} is checked first", about=())
        elif seconds is not None and earliest_timeout is not None and seconds >= earliest_timeout[0]:
            ck.r.report("W104", t.condition.span, f"this time bound can never fire: the one on line "
                        f"{earliest_timeout[1]} is reached first", about=(t.condition.span, earliest_timeout[2]))
        elif sooner is not None:
            ck.r.report("W104", t.condition.span, f"this time bound can never fire: the one on line "
                        f"{sooner.span.line} holds first (`time > Q` holds a tick after `time >= Q`)",
                        about=(t.condition.span, sooner.condition.span))
        elif info is not None and info.node is not None and (beyond := _beyond_limit(info.node, ck.limits)):
            limit = ck.limit_spans.get(beyond[1])
            ck.r.report("W104", t.condition.span, f"this condition can never fire: {beyond[0]}",
                        about=(t.condition.span,) + ((limit,) if limit else ()))
        seen.setdefault(key, t.span.line)
        if seconds is not None and (earliest_timeout is None or seconds < earliest_timeout[0]):
            earliest_timeout = (seconds, t.span.line, t.condition.span)
        # always true when it is first checked (a primitive's second tick): `true`, or a time bound of 0 s (alone
        # or as an `or` alternative)
        bound = _bound_seconds(ck, t.condition) if t.kind == "until" else None
        always = (info is not None and info.const is True) or (bound is not None and bound <= 0.0)
        if always and t.kind == "until" and blocked_by is None:
            blocked_by = (t.span.line, t.condition.span)


def _beyond_limit(expr: m.Expr, limits: m.Limits) -> Optional[tuple[str, str]]:
    """Why a condition cannot hold before a limit ends the run, and that limit's kind, if it compares a force
    or torque reading (an axis, its `abs`, or a `norm` of axes) with a constant beyond the skill's force or
    torque limit: the filtered reading conditions see never exceeds the raw one the limit judges."""
    if expr.kind == "bool":
        left, right = _beyond_limit(expr.left, limits), _beyond_limit(expr.right, limits)
        return (left or right) if expr.op == "and" else (left and right)
    if expr.kind != "compare" or len(expr.ops) != 1 or expr.ops[0] not in _FLIPPED:
        return None
    op, (reading, bound) = expr.ops[0], expr.operands
    if reading.kind == "const":
        op, reading, bound = _FLIPPED[op], bound, reading
    quantity, value = _wrench_quantity(reading), _constant(bound)
    if quantity is None or value is None:
        return None
    given = getattr(limits, quantity)
    limit = getattr(limits.with_defaults(), quantity)
    signed = _unwrap(reading).kind == "sensor"  # an axis can be negative; abs and norm cannot
    if op in (">", ">=") and (value > limit or (value == limit and op == ">")):
        pass
    elif op in ("<", "<=") and signed and (value < -limit or (value == -limit and op == "<")):
        pass
    else:
        return None
    unit = "N" if quantity == "force" else "Nm"
    source = "the skill's" if given is not None else "the default"
    return (f"the run ends first, at a {quantity} above {limit:g} {unit} ({source} `{quantity}` limit), so the reading "
            f"never gets past {value:g} {unit}; lower the bound, or raise the limit if the cell allows it", quantity)


def _constant(expr: m.Expr) -> Optional[float]:
    if expr.kind == "unary" and expr.op == "-":
        value = _constant(expr.operand)
        return None if value is None else -value
    return expr.value if expr.kind == "const" and not isinstance(expr.value, bool) else None


_FLIPPED = {">": "<", ">=": "<=", "<": ">", "<=": ">="}


def _unwrap(expr: m.Expr) -> m.Expr:
    while expr.kind == "signal":
        expr = expr.expr
    return expr


def _wrench_quantity(expr: m.Expr) -> Optional[str]:
    """`force` or `torque` for a reading of one of them (an axis, its `abs`, a `norm` of its axes)."""
    expr = _unwrap(expr)
    if expr.kind == "func" and expr.name in ("abs", "norm"):
        kinds = {_wrench_quantity(a) if _unwrap(a).kind == "sensor" else None for a in expr.args}
        return kinds.pop() if len(kinds) == 1 else None
    if expr.kind == "sensor" and expr.quantity in ("force", "torque"):
        return expr.quantity
    return None


def _bound_seconds(ck, condition: n.Expr) -> Optional[float]:
    """The Q (s) of a `time >= Q` / `time > Q` condition or `or` alternative, if it is a constant."""
    bound = _time_bound(condition)
    if bound is None:
        return None
    from amp_dsl.lang.checker.expressions import Context
    info = ck.expr.check(bound, Context())
    return float(info.const) if info.const is not None and not isinstance(info.const, bool) else None


def _timeout_seconds(ck, prim, priority: int, t: n.Transition) -> Optional[int]:
    """The tick a time bound first holds on (`timeout Q` and `time >= Q` at Q, `time > Q` a tick after
    where Q is a whole tick: the clock is exact), or None for a condition that is not one."""
    if t.kind == "timeout":
        info = ck.transition_infos.get((prim.name.name, priority), (None, None))[1]
        seconds = float(info.const) if info is not None and info.const is not None else None
        return None if seconds is None else _first_tick(seconds, strict=False)
    if not isinstance(t.condition, n.Compare):
        return None
    seconds = _bound_seconds(ck, t.condition)
    return None if seconds is None else _first_tick(seconds, strict=t.condition.ops[0] == ">")


def _first_tick(seconds: float, strict: bool) -> int:
    """The first tick k whose time k / rate is at least (`strict`: beyond) `seconds`."""
    if not math.isfinite(seconds) or abs(seconds) > 1e9:  # beyond a tick's resolution in a double
        return sys.maxsize if seconds > 0 else 0
    tick = max(0, math.ceil(seconds * CONTROL_RATE_HZ) - 1)
    while tick / CONTROL_RATE_HZ < seconds or (strict and tick / CONTROL_RATE_HZ == seconds):
        tick += 1
    return tick


def check_unused(ck: "SkillChecker") -> None:
    """W105 for params, frames, signals, trajectories and uses nothing refers to."""
    for item in ck.skill.items:
        if isinstance(item, (n.Param, n.FrameDecl, n.Signal, n.Trajectory)) and id(item) not in ck.duplicates:
            if item.name.name not in ck.scope.used:
                kind = {n.Param: "param", n.FrameDecl: "frame", n.Signal: "signal", n.Trajectory: "trajectory"}[type(item)]
                ck.r.report("W105", item.name.span, f"{kind} `{item.name.name}` is never used")
        elif isinstance(item, n.Use) and "use:" + item.name.name not in ck.scope.used:
            ck.r.report("W105", item.name.span, f"`use {item.name.name}` is never called; add "
                        f"`call {item.name.name} {{ on success -> ... }}`")
