"""Expressions: name resolution, types and dimensions (E011, E030-E032, W106)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional, Union

from amp_dsl.lang import model as m
from amp_dsl.lang import nodes as n
from amp_dsl.lang.diagnostics import Diagnostic, Reporter, did_you_mean
from amp_dsl.lang.nesting import MAX_DEPTH
from amp_dsl.lang.nesting import message as nesting_message
from amp_dsl.lang.printer import expression as expression_text
from amp_dsl.lang.units import (
    ANGLE,
    ANGULAR_AXES,
    AXES,
    DIMENSIONLESS,
    FREQUENCY,
    LINEAR_AXES,
    TIME,
    UNITS,
    Dim,
    compound_unit,
    example_unit,
    to_si,
)
from amp_dsl.lang.worlds import CONTROL_RATE_HZ

NUM, BOOL, ERROR = "num", "bool", "error"

#: the longest window of `mean`, `max_over`, `min_over`, `change`, `holds_for` (s): 60 000 control ticks of history
MAX_WINDOW_S = 60.0
#: the highest `lowpass` cutoff (Hz): the Nyquist frequency of the control rate
MAX_CUTOFF_HZ = CONTROL_RATE_HZ / 2

BUILTIN_FRAMES = ("world", "base", "tcp")
SEGMENTS = ("transfer", "assembly")
_SENSORS = {"force": LINEAR_AXES, "torque": ANGULAR_AXES, "pose": AXES, "velocity": AXES}
_POINTWISE = ("abs", "min", "max", "norm", "exp", "log", "sin", "cos", "sqrt")
_WINDOWED = ("mean", "max_over", "min_over", "change", "lowpass", "holds_for")
FUNCTIONS = _POINTWISE + _WINDOWED + tuple(_SENSORS)
FRAMED_SIGNALS = tuple(_SENSORS)  #: the signals that read in a frame as `pose(F).z`


@dataclass(slots=True)
class Info:
    """What the checker knows of one expression."""

    type: str
    node: Optional[m.Expr] = None
    dim: Dim = DIMENSIONLESS
    bare: bool = False            # a plain number written without a unit
    const: Optional[Union[float, bool]] = None
    reads_signals: bool = False   # reads anything but literals, params and `time`
    reads_time: bool = False
    privileged: bool = False      # depends on a `truth` frame
    depth: int = 1                # levels of the checked expression, the signals it reads included

    @property
    def is_bare_zero(self) -> bool:
        return self.bare and self.const == 0


ERR = Info(ERROR)


@dataclass
class Scope:
    """The names an expression may use; filled by the declarations pass."""

    params: dict[str, Info] = field(default_factory=dict)
    frames: dict[str, bool] = field(default_factory=dict)          # name -> privileged
    trajectories: set[str] = field(default_factory=set)
    signal_resolver: Optional[Callable[[str, n.Name], Optional[Info]]] = None
    signal_names: set[str] = field(default_factory=set)
    used: set[str] = field(default_factory=set)


@dataclass
class Context:
    """Where an expression stands: what it may read and how strictly it is judged."""

    privileged_ok: bool = False
    learned_axes: tuple[str, ...] = ()
    in_adaptive: bool = False
    in_primitive: bool = False   # a primitive's own expression (not a skill's signal, which any may read)


def _param_name(node: n.Expr) -> Optional[str]:
    return node.parts[0] if isinstance(node, n.Name) and len(node.parts) == 1 else None


def _dim_name(info: Info) -> str:
    if info.type == BOOL:
        return "a condition (true/false)"
    return info.dim.describe()


class ExpressionChecker:
    def __init__(self, reporter: Reporter, scope: Scope):
        self.r = reporter
        self.scope = scope
        self._texts: dict[int, str] = {}
        #: where each param is read, and the reports its reads caused as another dimension (`wanted`)
        self.param_reads: dict[str, set[n.Span]] = {}
        self.param_misreads: dict[str, list[tuple[Dim, n.Span, Diagnostic]]] = {}
        self._dispatch = {
            n.Number: self._number, n.Name: self._name, n.Boolean: self._boolean, n.Negate: self._negate,
            n.Binary: self._binary, n.Compare: self._compare, n.Logic: self._logic, n.Not: self._not,
            n.Call: self._call,
        }

    def text(self, node: n.Expr) -> str:
        """Canonical text of a node, printed once."""
        key = id(node)
        text = self._texts.get(key)
        if text is None:
            text = self._texts[key] = expression_text(node)
        return text

    # ---- public helpers ----------------------------------------------------

    def check(self, node: n.Expr, ctx: Context) -> Info:
        info = self._expr(node, ctx)
        if info.depth > MAX_DEPTH:  # only through signals: the parser bounds each written expression
            self.r.report("E001", node.span, nesting_message(MAX_DEPTH, signals=True))
            return ERR
        return info

    def checked(self, node: n.Expr, info: Info) -> m.Expression:
        unit = "bool" if info.type == BOOL else info.dim.si_unit()
        expr = info.node or m.Const.make(value=0.0)
        if info.const is not None and not (info.reads_signals or info.reads_time):
            expr = m.Const.make(value=info.const)  # folded: params and literals only
        return m.Expression.make(expr=expr, text=self.text(node),
                            unit=unit, span=node.span)

    def expect_dim(self, node: n.Expr, info: Info, dim: Dim, code: str, what: str) -> bool:
        """Report `code` unless `info` is a number of `dim` (a bare 0 fits any)."""
        if info.type == ERROR:
            return False
        if info.type == BOOL:
            self.r.report("E031", node.span, f"{what} must be {dim.describe()}, not a condition")
            return False
        if info.dim == dim or info.is_bare_zero:
            return True
        text = expression_text(node)
        if info.bare and not dim.is_dimensionless:
            self.r.report(code, node.span, f"{what} needs {dim.describe()}, but `{text}` has no unit; "
                          f"write it with one, e.g. `{text} {example_unit(dim)}`")
        else:
            self.r.report(code, node.span, f"{what} needs {dim.describe()}, but `{text}` is {_dim_name(info)}")
            self._misread(node, dim)
        return False

    def _misread(self, node: n.Expr, wanted: Dim) -> None:
        """Remember the report just made if `node` is a param read as `wanted` (its declaration may be
        what is wrong: see `declarations.place_param_misreads`)."""
        name = _param_name(node)
        if name in self.scope.params:
            self.param_misreads.setdefault(name, []).append((wanted, node.span, self.r.diagnostics[-1]))

    def expect_bool(self, node: n.Expr, info: Info, what: str) -> bool:
        if info.type == NUM:
            self.r.report("E031", node.span, f"{what} must be a condition (true/false), "
                          f"but `{expression_text(node)}` is {_dim_name(info)}")
            return False
        return info.type == BOOL

    def expect_num(self, node: n.Expr, info: Info, what: str) -> bool:
        if info.type == BOOL:
            self.r.report("E031", node.span, f"{what} must be a number, but `{expression_text(node)}` is a condition")
            return False
        return info.type == NUM

    def quantity(self, node: n.Expr, dim: Dim, what: str, code: str = "E030") -> Optional[float]:
        """The SI value of a constant expression of dimension `dim`, or None after reporting why not (ground
        truth is no constant: E031 says so, without W106's advice on where truth may be read)."""
        info = self.check(node, Context(privileged_ok=True))
        if not self.expect_dim(node, info, dim, code, what):
            return None
        return self.constant(node, info, what)

    def finite(self, node: n.Expr, value: float) -> bool:
        """True if `value` (the constant `node` stands for, in SI) is a finite number, else report E031."""
        if math.isfinite(value):
            return True
        self.r.report("E031", node.span, f"`{self.text(node)}` is not a finite number; change it so that its "
                      "value is finite")
        return False

    def constant(self, node: n.Expr, info: Info, what: str) -> Optional[float]:
        """The value of a constant expression, or report E031 and return None."""
        if info.type == ERROR:
            return None
        if info.const is None or isinstance(info.const, bool):
            self.r.report("E031", node.span, f"{what} must be a constant (numbers and params only)")
            return None
        return float(info.const)

    # ---- nodes ---------------------------------------------------------------

    def _expr(self, node: n.Expr, ctx: Context) -> Info:
        return self._dispatch[type(node)](node, ctx)

    def _number(self, node: n.Number, ctx: Context) -> Info:
        value = float(node.text)
        if node.unit is None:
            return Info(NUM, m.Const.make(value=value), DIMENSIONLESS, bare=True, const=value)
        si, dim = to_si(value, node.unit, node.text), UNITS[node.unit][1]
        if not self.finite(node, si):  # `1e308 N/mm` overflows in SI
            return ERR
        return Info(NUM, m.Const.make(value=si), dim, const=si)

    def _boolean(self, node: n.Boolean, ctx: Context) -> Info:
        return Info(BOOL, m.Const.make(value=node.value), const=node.value)

    def _negate(self, node: n.Negate, ctx: Context) -> Info:
        inner = self._expr(node.operand, ctx)
        if inner.type == ERROR or not self.expect_num(node.operand, inner, "the operand of `-`"):
            return ERR
        const = -inner.const if inner.const is not None else None
        out = _derive(inner, m.Unary.make(op="-", operand=inner.node), inner.dim, const, inner)
        out.bare = inner.bare
        return out

    def _not(self, node: n.Not, ctx: Context) -> Info:
        inner = self._expr(node.operand, ctx)
        if inner.type == ERROR or not self.expect_bool(node.operand, inner, "the operand of `not`"):
            return ERR
        const = (not inner.const) if inner.const is not None else None
        out = _derive(inner, m.Unary.make(op="not", operand=inner.node), DIMENSIONLESS, const, inner)
        out.type = BOOL
        return out

    def _logic(self, node: n.Logic, ctx: Context) -> Info:
        left, right = self._expr(node.left, ctx), self._expr(node.right, ctx)
        ok_left = left.type == ERROR or self.expect_bool(node.left, left, f"each side of `{node.op}`")
        ok_right = right.type == ERROR or self.expect_bool(node.right, right, f"each side of `{node.op}`")
        if ERROR in (left.type, right.type) or not (ok_left and ok_right):
            return ERR
        const = None
        if left.const is not None and right.const is not None:
            const = (left.const and right.const) if node.op == "and" else (left.const or right.const)
        out = _derive(left, m.BoolOp.make(op=node.op, left=left.node, right=right.node), DIMENSIONLESS, const, left, right)
        out.type = BOOL
        return out

    def _binary(self, node: n.Binary, ctx: Context) -> Info:
        if (node.op == "/" and isinstance(node.left, n.Number) and node.left.unit and isinstance(node.right, n.Name)
                and node.right.parts[0] in UNITS and len(node.right.parts) == 1
                and f"{node.left.unit}/{node.right.parts[0]}" not in UNITS):  # `10 mm / s` is told to drop a space
            return self._unknown(node.right, compound_unit(node.left.unit, node.right.parts[0]))
        left, right = self._expr(node.left, ctx), self._expr(node.right, ctx)
        if ERROR in (left.type, right.type):
            return ERR
        ok = self.expect_num(node.left, left, f"each side of `{node.op}`")
        ok = self.expect_num(node.right, right, f"each side of `{node.op}`") and ok
        if not ok:
            return ERR
        arith = m.Arith.make(op=node.op, left=left.node, right=right.node)
        if node.op in "+-":
            dim = self._same_dim(node, node.left, left, node.right, right, f"`{node.op}`")
            if dim is None:
                return ERR
            const = None
            if left.const is not None and right.const is not None:
                const = left.const + right.const if node.op == "+" else left.const - right.const
            out = _derive(left, arith, dim, const, left, right)
        else:
            dim = left.dim * right.dim if node.op == "*" else left.dim / right.dim
            if node.op == "/" and right.const == 0:
                self.r.report("E031", node.right.span, f"division by zero: `{self.text(node.right)}` is zero")
                return ERR
            const = None
            if left.const is not None and right.const is not None:
                const = left.const * right.const if node.op == "*" else left.const / right.const
            out = _derive(left, arith, dim, const, left, right)
        if out.const is not None and not self.finite(node, out.const):
            return ERR
        out.bare = left.bare and right.bare
        return out

    def _same_dim(self, node, lnode, left: Info, rnode, right: Info, what: str) -> Optional[Dim]:
        """The common dimension of two operands, or report E030."""
        if left.dim == right.dim:
            return left.dim
        if left.is_bare_zero:
            return right.dim
        if right.is_bare_zero:
            return left.dim
        for bare_node, bare, other in ((lnode, left, right), (rnode, right, left)):
            if bare.bare and not other.dim.is_dimensionless:
                text = expression_text(bare_node)
                self.r.report("E030", bare_node.span, f"`{text}` has no unit but is combined by {what} with "
                              f"{other.dim.describe()}; write e.g. `{text} {example_unit(other.dim)}`")
                return None
        self.r.report("E030", node.span, f"{what} combines {left.dim.describe()} (`{expression_text(lnode)}`) "
                      f"with {right.dim.describe()} (`{expression_text(rnode)}`)")
        params = [(side, wanted) for side, wanted in ((lnode, right.dim), (rnode, left.dim))
                  if _param_name(side) in self.scope.params]
        if len(params) == 1:  # with a param on each side, either may be the wrong one
            self._misread(*params[0])
        return None

    def _compare(self, node: n.Compare, ctx: Context) -> Info:
        infos = [self._expr(o, ctx) for o in node.operands]
        if any(i.type == ERROR for i in infos):
            return ERR
        ok = True
        for op, (ln, li), (rn, ri) in zip(node.ops, zip(node.operands, infos), zip(node.operands[1:], infos[1:])):
            if li.type == BOOL or ri.type == BOOL:
                if op in ("==", "!=") and li.type == ri.type:
                    continue
                self.r.report("E031", node.span, f"`{op}` compares numbers, but one side is a condition")
                ok = False
                continue
            if self._same_dim(node, ln, li, rn, ri, f"`{op}`") is None:
                ok = False
        if not ok:
            return ERR
        const = None
        if all(i.const is not None for i in infos):
            const = all(_compare(op, a.const, b.const) for op, a, b in zip(node.ops, infos, infos[1:]))
        out = _derive(infos[0], m.Compare.make(ops=node.ops, operands=tuple(i.node for i in infos)),
                      DIMENSIONLESS, const, *infos)
        out.type = BOOL
        return out

    # ---- names -----------------------------------------------------------------

    def _name(self, node: n.Name, ctx: Context) -> Info:
        parts = node.parts
        head = parts[0]
        if len(parts) == 1:
            return self._simple_name(node, head, ctx)
        if head in _SENSORS and len(parts) == 2 and head not in self.scope.frames:
            return self._sensor(node, head, parts[1], None, ctx)
        if head == "net" and parts[1:] == ("time",):
            return Info(NUM, m.Clock.make(which="net_time"), TIME, reads_signals=True)
        if head == "tool" and len(parts) == 2:
            if parts[1] in ("done", "closed"):
                return Info(BOOL, m.ToolState.make(which=parts[1]), reads_signals=True)
            return self._unknown(node, f"`tool` has `tool.done` and `tool.closed`, not `{node.dotted}`")
        if head == "action" and len(parts) == 2:
            if parts[1] in ctx.learned_axes:
                return Info(NUM, m.Action.make(axis=parts[1]), reads_signals=True)
            if not ctx.in_adaptive:
                return self._unknown(node, f"`{node.dotted}` exists only inside an adaptive primitive")
            return self._unknown(node, f"`{node.dotted}`: axis `{parts[1]}` is not learned here; learned axes: "
                                 + (", ".join(ctx.learned_axes) or "none"))
        if head in self.scope.trajectories:
            return self._trajectory(node, ctx)
        if head in self.scope.frames or head in BUILTIN_FRAMES:
            if len(parts) == 2 and parts[1] in AXES:
                self._use_frame(node, head, ctx)
                return Info(NUM, m.FrameCoord.make(frame=head, axis=parts[1]),
                            ANGLE if parts[1] in ANGULAR_AXES else UNITS["m"][1], reads_signals=True,
                            privileged=self.scope.frames.get(head, False))
            return self._unknown(node, f"`{node.dotted}`: a frame has coordinates {', '.join(AXES)}")
        candidates = [f"{s}.{a}" for s, axes in _SENSORS.items() for a in axes]
        candidates += ["net.time", "tool.done", "tool.closed"] + [f"{f}.x" for f in self.scope.frames]
        return self._unknown(node, f"unknown name `{node.dotted}`" + did_you_mean(node.dotted, candidates))

    def _simple_name(self, node: n.Name, name: str, ctx: Context) -> Info:
        if name == "time":
            return Info(NUM, m.Clock.make(which="time"), TIME, reads_time=True)
        if name == "steps":
            if ctx.in_primitive and not ctx.in_adaptive:
                return self._unknown(node, "`steps` (the decisions taken) exists only inside an adaptive "
                                           "primitive: here it would stay 0")
            return Info(NUM, m.Clock.make(which="steps"), DIMENSIONLESS, reads_signals=True)
        if name == "pi":
            return Info(NUM, m.Const.make(value=math.pi), DIMENSIONLESS, const=math.pi)
        if name == "contact_force_n":
            if not ctx.privileged_ok:
                self.r.report("W106", node.span, "`contact_force_n` is ground truth (a real cell does not measure "
                              "it); use it only in `reward` or `success`")
            return Info(NUM, m.GroundTruth.make(), UNITS["N"][1], reads_signals=True, privileged=True)
        if name in self.scope.params:
            self.scope.used.add(name)
            self.param_reads.setdefault(name, set()).add(node.span)
            p = self.scope.params[name]
            if p.type == ERROR:
                return ERR  # its definition already reported
            return Info(p.type, p.node, p.dim, const=p.const)
        if name in self.scope.signal_names and self.scope.signal_resolver:
            self.scope.used.add(name)
            info = self.scope.signal_resolver(name, node)
            if info is None or info.type == ERROR:
                return ERR
            if info.privileged and not ctx.privileged_ok:
                self.r.report("W106", node.span, f"signal `{name}` reads ground truth (a `truth` frame or "
                              "`contact_force_n`, which a real cell does not have); use it only in `reward` or "
                              "`success`")
            out = Info(info.type, m.SignalRef.make(name=name, expr=info.node), info.dim, const=None,
                       reads_signals=info.reads_signals, reads_time=info.reads_time, privileged=info.privileged,
                       depth=info.depth + 1)
            if not info.reads_signals and not info.reads_time:
                out.const = info.const
            return out
        if name in self.scope.frames or name in BUILTIN_FRAMES:
            self.r.report("E031", node.span, f"`{name}` is a frame, not a number; use `{name}.x` or `pose({name}).x`")
            return ERR
        if name in UNITS:
            return self._unknown(node, f"unknown name `{name}`; a unit is written right after its number "
                                 f"without a space before `/` (e.g. `10 mm/s`)")
        candidates = [*self.scope.params, *self.scope.signal_names, "time", "steps", "pi", "contact_force_n"]
        return self._unknown(node, f"unknown name `{name}`" + did_you_mean(name, candidates))

    def _sensor(self, node, quantity: str, axis: str, frame: Optional[str], ctx: Context) -> Info:
        allowed = _SENSORS[quantity]
        if axis not in allowed:
            hint = ""
            if quantity == "force" and axis in ANGULAR_AXES:
                hint = f"; rotations are `torque.{axis}`"
            elif quantity == "torque" and axis in LINEAR_AXES:
                hint = f"; translations are `force.{axis}`"
            return self._unknown(node, f"`{quantity}` has axes {' '.join(allowed)}, not `{axis}`{hint}")
        if quantity == "force":
            dim = UNITS["N"][1]
        elif quantity == "torque":
            dim = UNITS["Nm"][1]
        elif quantity == "pose":
            dim = UNITS["m"][1] if axis in LINEAR_AXES else ANGLE
        else:
            dim = UNITS["m/s"][1] if axis in LINEAR_AXES else UNITS["rad/s"][1]
        privileged = self.scope.frames.get(frame, False) if frame else False
        return Info(NUM, m.Sensor.make(quantity=quantity, axis=axis, frame=frame), dim,
                    reads_signals=True, privileged=privileged)

    def _trajectory(self, node: n.Name, ctx: Context) -> Info:
        parts = node.parts
        self.scope.used.add(parts[0])
        if len(parts) != 3 or parts[1] not in SEGMENTS or parts[2] not in ("phase", "done"):
            return self._unknown(node, f"`{node.dotted}`: a trajectory offers `{parts[0]}.transfer.phase`, "
                                 f"`{parts[0]}.transfer.done`, `{parts[0]}.assembly.phase` and `{parts[0]}.assembly.done`")
        expr = m.TrajState.make(trajectory=parts[0], segment=parts[1], which=parts[2])
        if parts[2] == "done":
            return Info(BOOL, expr, reads_signals=True)
        return Info(NUM, expr, DIMENSIONLESS, reads_signals=True)

    def _use_frame(self, node, frame: str, ctx: Context) -> None:
        self.scope.used.add(frame)
        if self.scope.frames.get(frame, False) and not ctx.privileged_ok:
            self.r.report("W106", node.span, f"frame `{frame}` is a `truth` frame (ground truth a real cell does "
                          "not have); use it only in `reward` or `success`")

    def _unknown(self, node, message: str) -> Info:
        self.r.report("E011", node.span, message)
        return ERR

    # ---- calls -------------------------------------------------------------------

    def _call(self, node: n.Call, ctx: Context) -> Info:
        fn = node.function
        if fn in _SENSORS:
            return self._frame_sensor(node, ctx)
        if fn not in _POINTWISE and fn not in _WINDOWED:
            self.r.report("E032", node.function_span, f"unknown function `{fn}`" + did_you_mean(fn, FUNCTIONS))
            return ERR
        if node.attrs:
            self.r.report("E032", node.span, f"`{fn}(...)` is a number; it has no `.{node.attrs[0]}`")
            return ERR
        if fn in _WINDOWED:
            return self._window(node, ctx)
        arity = {"abs": (1, 1), "exp": (1, 1), "log": (1, 1), "sin": (1, 1), "cos": (1, 1), "sqrt": (1, 1),
                 "norm": (1, 99), "min": (2, 99), "max": (2, 99)}[fn]
        if not arity[0] <= len(node.args) <= arity[1]:
            want = "one argument" if arity == (1, 1) else f"at least {arity[0]} arguments"
            self.r.report("E032", node.span, f"`{fn}` takes {want}, got {len(node.args)}")
            return ERR
        args = [self._expr(a, ctx) for a in node.args]
        if any(a.type == ERROR for a in args):
            return ERR
        if not all(self.expect_num(an, a, f"the argument of `{fn}`") for an, a in zip(node.args, args)):
            return ERR
        first = args[0]
        if fn in ("exp", "log"):
            if not self.expect_dim(node.args[0], first, DIMENSIONLESS, "E030", f"`{fn}`"):
                return ERR
            dim = DIMENSIONLESS
        elif fn in ("sin", "cos"):
            if first.dim != ANGLE and not first.is_bare_zero:
                text = expression_text(node.args[0])
                self.r.report("E030", node.args[0].span, f"`{fn}` takes an angle, but `{text}` is "
                              f"{_dim_name(first)}; write the angle with a unit, e.g. `360 deg * time / 2 s`")
                return ERR
            dim = DIMENSIONLESS
        elif fn == "sqrt":
            dim = first.dim.halved()
            if dim is None:
                self.r.report("E030", node.args[0].span, f"`sqrt` of {first.dim.describe()} has no dimension")
                return ERR
        else:
            dim = first.dim
            for an, a in zip(node.args[1:], args[1:]):
                if self._same_dim(node, node.args[0], first, an, a, f"`{fn}`") is None:
                    return ERR
                if first.is_bare_zero:
                    dim = a.dim
        const = None
        if all(a.const is not None for a in args):
            const = _fold(fn, [float(a.const) for a in args])
            if not self.finite(node, const):
                return ERR
        out = _derive(first, m.Func.make(name=fn, args=tuple(a.node for a in args)), dim, const, *args)
        out.bare = all(a.bare for a in args) and dim.is_dimensionless
        return out

    def _window(self, node: n.Call, ctx: Context) -> Info:
        fn = node.function
        if len(node.args) != 2:
            second = "a frequency" if fn == "lowpass" else "a duration"
            self.r.report("E032", node.span, f"`{fn}` takes two arguments (a signal and {second}), got {len(node.args)}")
            return ERR
        arg = self._expr(node.args[0], ctx)
        window = self._expr(node.args[1], ctx)
        if ERROR in (arg.type, window.type):
            return ERR
        if fn == "holds_for":
            if not self.expect_bool(node.args[0], arg, "the first argument of `holds_for`"):
                return ERR
        elif not self.expect_num(node.args[0], arg, f"the first argument of `{fn}`"):
            return ERR
        want = FREQUENCY if fn == "lowpass" else TIME
        if not self.expect_dim(node.args[1], window, want, "E030", f"the second argument of `{fn}`"):
            return ERR
        if window.const is None or float(window.const) <= 0:
            self.r.report("E032", node.args[1].span, f"the second argument of `{fn}` must be a positive constant")
            return ERR
        if fn == "lowpass" and window.const > MAX_CUTOFF_HZ:
            self.r.report("E032", node.args[1].span, f"the cutoff of `lowpass` is at most {MAX_CUTOFF_HZ:g} Hz, half "
                          f"the {CONTROL_RATE_HZ:g} Hz control rate; choose a lower cutoff")
            return ERR
        if fn != "lowpass" and window.const > MAX_WINDOW_S:
            self.r.report("E032", node.args[1].span, f"the window of `{fn}` is at most {MAX_WINDOW_S:g} s (the "
                          "history is kept tick by tick); choose a shorter window")
            return ERR
        out = _derive(arg, m.Window.make(name=fn, arg=arg.node, param=float(window.const)), arg.dim, None, arg)
        out.type = BOOL if fn == "holds_for" else NUM
        out.reads_signals = True
        return out

    def _frame_sensor(self, node: n.Call, ctx: Context) -> Info:
        fn = node.function
        if len(node.args) != 1 or not isinstance(node.args[0], n.Name) or len(node.args[0].parts) != 1:
            self.r.report("E032", node.span, f"`{fn}(F)` takes one frame name, e.g. `{fn}(slot).z`")
            return ERR
        frame = node.args[0].parts[0]
        if frame not in self.scope.frames and frame not in BUILTIN_FRAMES:
            names = list(self.scope.frames) + list(BUILTIN_FRAMES)
            return self._unknown(node.args[0], f"unknown frame `{frame}`" + did_you_mean(frame, names))
        if len(node.attrs) != 1:
            self.r.report("E032", node.span, f"`{fn}({frame})` needs one axis, e.g. `{fn}({frame}).z`")
            return ERR
        self._use_frame(node.args[0], frame, ctx)
        return self._sensor(node, fn, node.attrs[0], frame, ctx)


def _derive(base: Info, node: m.Expr, dim: Dim, const, *parts: Info) -> Info:
    signals = time = privileged = False
    depth = 0
    for p in parts:
        signals = signals or p.reads_signals
        time = time or p.reads_time
        privileged = privileged or p.privileged
        depth = max(depth, p.depth)
    return Info(base.type, node, dim, False, const, signals, time, privileged, depth + 1)


def _compare(op: str, a, b) -> bool:
    return {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b, "==": a == b, "!=": a != b}[op]


def _fold(fn: str, args: list[float]) -> float:
    """The value of a pointwise function of constants; nan where it has none (`log(0)`, `exp(1000)`)."""
    try:
        value = {
            "abs": lambda: abs(args[0]), "exp": lambda: math.exp(args[0]), "log": lambda: math.log(args[0]),
            "sin": lambda: math.sin(args[0]), "cos": lambda: math.cos(args[0]), "sqrt": lambda: math.sqrt(args[0]),
            "min": lambda: min(args), "max": lambda: max(args), "norm": lambda: math.hypot(*args),
        }[fn]()
    except (ValueError, OverflowError):
        return math.nan
    return value
