"""Syntax nodes: what the parser saw, with source spans, before any checking."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Optional, Union

from amp_dsl.lang.frozen import Frozen


@dataclass(frozen=True, slots=True)
class Span:
    """A source range; lines and columns are 1-based, `end_column` is exclusive."""

    line: int
    column: int
    end_line: int
    end_column: int

    def cover(self, other: "Span") -> "Span":
        """The smallest span holding both `self` and `other`."""
        start = min((self.line, self.column), (other.line, other.column))
        end = max((self.end_line, self.end_column), (other.end_line, other.end_column))
        return Span(start[0], start[1], end[0], end[1])


class Node(Frozen):
    """Base of syntax nodes; the parser builds them with `make`."""

    span: Span


# ---- expressions -----------------------------------------------------------


class Number(Node):
    text: str
    unit: Optional[str] = None
    unit_span: Optional[Span] = None


class Name(Node):
    parts: tuple[str, ...]

    @property
    def dotted(self) -> str:
        return ".".join(self.parts)


class Boolean(Node):
    value: bool


class Negate(Node):
    operand: "Expr"


class Binary(Node):
    op: Literal["+", "-", "*", "/"]
    left: "Expr"
    right: "Expr"


class Compare(Node):
    operands: tuple["Expr", ...]
    ops: tuple[str, ...]


class Logic(Node):
    op: Literal["and", "or"]
    left: "Expr"
    right: "Expr"


class Not(Node):
    operand: "Expr"


class Call(Node):
    function: str
    function_span: Span
    args: tuple["Expr", ...]
    attrs: tuple[str, ...] = ()


Expr = Union[Number, Name, Boolean, Negate, Binary, Compare, Logic, Not, Call]


# ---- shared pieces -----------------------------------------------------------


class Ident(Node):
    """A name token where a declaration or reference needs its own span."""

    name: str


class Kwarg(Node):
    name: Ident
    value: Expr


class Triple(Node):
    items: tuple[Expr, Expr, Expr]


class Dotted(Node):
    parts: tuple[str, ...]

    @property
    def dotted(self) -> str:
        return ".".join(self.parts)


class Target(Node):
    kind: Literal["state", "success", "failure"]
    name: Optional[str] = None
    reason: Optional[str] = None


# ---- skill-level declarations ------------------------------------------------


class WorldBuiltin(Node):
    name: Ident
    args: tuple[Kwarg, ...] = ()
    has_parens: bool = False


class WorldFile(Node):
    path: str
    path_span: Span


class Param(Node):
    name: Ident
    value: Expr


class Signal(Node):
    name: Ident
    value: Expr


class StartDecl(Node):
    name: Ident


class FrameRef(Node):
    kind: Literal["frame", "object", "truth"]
    name: Ident
    site: Optional[Ident] = None


class FrameDecl(Node):
    name: Ident
    ref: FrameRef
    offset: Optional[Triple] = None
    rotate: Optional[Triple] = None


class TrajOption(Node):
    kind: Literal["relative", "via_auto", "via_at", "kernels"]
    frame: Optional[Ident] = None
    values: tuple[Expr, ...] = ()


class Trajectory(Node):
    name: Ident
    path: str
    path_span: Span
    options: tuple[TrajOption, ...]


class Use(Node):
    name: Ident
    path: str
    path_span: Span
    args: tuple[Kwarg, ...] = ()
    has_with: bool = False


class Limit(Node):
    kind: Literal["force", "torque", "velocity", "time"]
    value: Expr


class WorkspaceLimit(Node):
    low: Triple
    high: Triple


class Limits(Node):
    entries: tuple[Union[Limit, WorkspaceLimit], ...]


class RandomEntry(Node):
    target: Dotted
    distribution: Literal["normal", "uniform"]
    args: tuple[Expr, ...]


class Randomize(Node):
    entries: tuple[RandomEntry, ...]


class VerifyItem(Node):
    kind: Literal["runs", "success", "duration", "peak_force"]
    value: Expr


class Verify(Node):
    items: tuple[VerifyItem, ...]


# ---- primitive lines -----------------------------------------------------------


class FrameUse(Node):
    name: Ident
    tracking: Optional[Literal["fixed", "moving"]] = None


class Range(Node):
    low: Expr
    high: Expr
    unit: Optional[str] = None
    unit_span: Optional[Span] = None


class Setpoint(Node):
    """One axis command; `kind` says which of the grammar's set-point forms it is."""

    kind: Literal["fixed", "follow", "learned", "step", "residual", "residual_follow"]
    mode: Optional[Literal["position", "velocity", "force"]] = None
    value: Optional[Expr] = None
    trajectory: Optional[Dotted] = None
    residual_mode: Optional[Literal["position", "velocity", "force"]] = None
    range: Optional[Range] = None


class AxisLine(Node):
    axes: tuple[Ident, ...]
    setpoint: Setpoint


class StiffnessLine(Node):
    axes: tuple[Ident, ...]
    value: Expr


class ToolLine(Node):
    action: Literal["open", "close"]


class Transition(Node):
    kind: Literal["until", "timeout"]
    condition: Expr
    target: Target


class Defaults(Node):
    items: tuple[Union[FrameUse, AxisLine, StiffnessLine], ...]


# ---- learn block -----------------------------------------------------------------


class LearnAlgorithm(Node):
    name: Ident


class LearnObserve(Node):
    values: tuple[Expr, ...]


class LearnReward(Node):
    event: Optional[Literal["success", "failure", "end"]] = None
    value: Expr


class LearnValue(Node):
    """`rate`, `episodes` and `success`: one keyword, one expression."""

    key: Literal["rate", "episodes", "success"]
    value: Expr


class LearnHorizon(Node):
    value: Expr
    fixed: bool = False


class LearnNoise(Node):
    kind: Literal["gaussian", "ornstein_uhlenbeck"]
    args: tuple[Kwarg, ...]


class LearnCurriculum(Node):
    target: Dotted
    start: Expr
    stop: Expr
    step: Expr
    raise_at: Expr
    lower_at: Expr


class HyperList(Node):
    items: tuple[Expr, ...]


class HyperString(Node):
    value: str


class HyperEntry(Node):
    name: Ident
    value: Union[Expr, HyperList, HyperString]


class LearnHyper(Node):
    entries: tuple[HyperEntry, ...]


class LearnPolicy(Node):
    path: str


LearnItem = Union[
    LearnAlgorithm, LearnObserve, LearnReward, LearnValue, LearnHorizon,
    LearnNoise, LearnCurriculum, LearnHyper, LearnPolicy,
]


class Learn(Node):
    items: tuple[LearnItem, ...]


PrimItem = Union[FrameUse, AxisLine, StiffnessLine, ToolLine, Transition, Learn]


class Primitive(Node):
    name: Ident
    adaptive: bool
    description: Optional[str] = None
    items: tuple[PrimItem, ...]


class CallBranch(Node):
    outcome: Literal["success", "failure"]
    target: Target


class CallState(Node):
    name: Ident
    branches: tuple[CallBranch, ...]


SkillItem = Union[
    WorldBuiltin, WorldFile, Param, Signal, StartDecl, FrameDecl, Trajectory, Use,
    Limits, Randomize, Defaults, Verify, Primitive, CallState,
]


class Skill(Node):
    name: Ident
    description: Optional[str] = None
    items: tuple[SkillItem, ...]


class Comment(Frozen):
    line: int
    column: int
    text: str


class SourceFile(Frozen):
    """A parsed file: the skill plus, when asked for, its comments (for the formatter)."""

    skill: Skill
    comments: tuple[Comment, ...] = ()

