"""Syntax nodes: what the parser saw, with source spans, before any checking."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal, Optional, Union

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

    def within(self, outer: "Span") -> bool:
        """Whether this range lies inside `outer`."""
        return ((outer.line, outer.column) <= (self.line, self.column)
                and (self.end_line, self.end_column) <= (outer.end_line, outer.end_column))


class Node(Frozen):
    """Base of syntax nodes; the parser builds them with `make`."""

    span: Span


# ---- expressions -----------------------------------------------------------


class Number(Node):
    rule: Literal["number"] = "number"
    text: str
    unit: Optional[str] = None
    unit_span: Optional[Span] = None


class Name(Node):
    rule: Literal["name"] = "name"
    parts: tuple[str, ...]

    @property
    def dotted(self) -> str:
        return ".".join(self.parts)


class Boolean(Node):
    rule: Literal["boolean"] = "boolean"
    value: bool


class Negate(Node):
    rule: Literal["negate"] = "negate"
    operand: "Expr"


class Binary(Node):
    rule: Literal["binary"] = "binary"
    op: Literal["+", "-", "*", "/"]
    left: "Expr"
    right: "Expr"


class Compare(Node):
    rule: Literal["compare"] = "compare"
    operands: tuple["Expr", ...]
    ops: tuple[str, ...]


class Logic(Node):
    rule: Literal["logic"] = "logic"
    op: Literal["and", "or"]
    left: "Expr"
    right: "Expr"


class Not(Node):
    rule: Literal["not"] = "not"
    operand: "Expr"


class Call(Node):
    rule: Literal["call"] = "call"
    function: str
    function_span: Span
    args: tuple["Expr", ...]
    attrs: tuple[str, ...] = ()


Expr = Union[Number, Name, Boolean, Negate, Binary, Compare, Logic, Not, Call]


# ---- shared pieces -----------------------------------------------------------


class Ident(Node):
    """A name token where a declaration or reference needs its own span."""

    rule: Literal["ident"] = "ident"

    name: str


class Kwarg(Node):
    rule: Literal["kwarg"] = "kwarg"
    name: Ident
    value: Expr


class Triple(Node):
    rule: Literal["triple"] = "triple"
    items: tuple[Expr, Expr, Expr]


class Dotted(Node):
    rule: Literal["dotted"] = "dotted"
    parts: tuple[str, ...]

    @property
    def dotted(self) -> str:
        return ".".join(self.parts)


class Target(Node):
    rule: Literal["target"] = "target"
    kind: Literal["state", "success", "failure"]
    name: Optional[str] = None
    reason: Optional[str] = None


# ---- skill-level declarations ------------------------------------------------


class WorldBuiltin(Node):
    rule: Literal["world_builtin"] = "world_builtin"
    name: Ident
    args: tuple[Kwarg, ...] = ()
    has_parens: bool = False


class WorldFile(Node):
    rule: Literal["world_file"] = "world_file"
    path: str
    path_span: Span


class Param(Node):
    rule: Literal["param"] = "param"
    name: Ident
    value: Expr


class Signal(Node):
    rule: Literal["signal"] = "signal"
    name: Ident
    value: Expr


class StartDecl(Node):
    rule: Literal["start_decl"] = "start_decl"
    name: Ident


class FrameRef(Node):
    rule: Literal["frame_ref"] = "frame_ref"
    kind: Literal["frame", "object", "truth"]
    name: Ident
    site: Optional[Ident] = None


class FrameDecl(Node):
    rule: Literal["frame_decl"] = "frame_decl"
    name: Ident
    ref: FrameRef
    offset: Optional[Triple] = None
    rotate: Optional[Triple] = None


class TrajOption(Node):
    rule: Literal["traj_option"] = "traj_option"
    kind: Literal["relative", "via_auto", "via_at", "kernels"]
    frame: Optional[Ident] = None
    values: tuple[Expr, ...] = ()


class Trajectory(Node):
    rule: Literal["trajectory"] = "trajectory"
    name: Ident
    path: str
    path_span: Span
    options: tuple[TrajOption, ...]


class Use(Node):
    rule: Literal["use"] = "use"
    name: Ident
    path: str
    path_span: Span
    args: tuple[Kwarg, ...] = ()
    has_with: bool = False


class Limit(Node):
    rule: Literal["limit"] = "limit"
    kind: Literal["force", "torque", "velocity", "time"]
    value: Expr


class WorkspaceLimit(Node):
    rule: Literal["workspace_limit"] = "workspace_limit"
    low: Triple
    high: Triple


class Limits(Node):
    rule: Literal["limits"] = "limits"
    entries: tuple[Union[Limit, WorkspaceLimit], ...]


class RandomEntry(Node):
    rule: Literal["random_entry"] = "random_entry"
    target: Dotted
    distribution: Literal["normal", "uniform"]
    args: tuple[Expr, ...]


class Randomize(Node):
    rule: Literal["randomize"] = "randomize"
    entries: tuple[RandomEntry, ...]


class VerifyItem(Node):
    rule: Literal["verify_item"] = "verify_item"
    kind: Literal["runs", "success", "duration", "peak_force"]
    value: Expr


class Verify(Node):
    rule: Literal["verify"] = "verify"
    items: tuple[VerifyItem, ...]


# ---- primitive lines -----------------------------------------------------------


class FrameUse(Node):
    rule: Literal["frame_use"] = "frame_use"
    name: Ident
    tracking: Optional[Literal["fixed", "moving"]] = None


class Range(Node):
    rule: Literal["range"] = "range"
    low: Expr
    high: Expr
    unit: Optional[str] = None
    unit_span: Optional[Span] = None


class Setpoint(Node):
    """One axis command; `kind` says which of the grammar's set-point forms it is."""

    rule: Literal["setpoint"] = "setpoint"

    kind: Literal["fixed", "follow", "learned", "step", "residual", "residual_follow"]
    mode: Optional[Literal["position", "velocity", "force"]] = None
    value: Optional[Expr] = None
    trajectory: Optional[Dotted] = None
    residual_mode: Optional[Literal["position", "velocity", "force"]] = None
    range: Optional[Range] = None


class AxisLine(Node):
    rule: Literal["axis_line"] = "axis_line"
    axes: tuple[Ident, ...]
    setpoint: Setpoint


class AxisValueLine(Node):
    """`KEYWORD AXES: Q`: one quantity for several axes (a stiffness or a speed)."""

    keyword: ClassVar[str]
    axes: tuple[Ident, ...]
    value: Expr


class StiffnessLine(AxisValueLine):
    rule: Literal["stiffness_line"] = "stiffness_line"
    keyword: ClassVar[str] = "stiffness"


class SpeedLine(AxisValueLine):
    """How fast the controller may move those axes towards their set-points."""

    rule: Literal["speed_line"] = "speed_line"
    keyword: ClassVar[str] = "speed"


class ToolLine(Node):
    rule: Literal["tool_line"] = "tool_line"
    action: Literal["open", "close"]


class Transition(Node):
    rule: Literal["transition"] = "transition"
    kind: Literal["until", "timeout"]
    condition: Expr
    target: Target


class Defaults(Node):
    rule: Literal["defaults"] = "defaults"
    items: tuple[Union[FrameUse, AxisLine, StiffnessLine, SpeedLine], ...]


# ---- learn block -----------------------------------------------------------------


class LearnAlgorithm(Node):
    rule: Literal["learn_algorithm"] = "learn_algorithm"
    name: Ident


class LearnObserve(Node):
    rule: Literal["learn_observe"] = "learn_observe"
    values: tuple[Expr, ...]


class LearnReward(Node):
    rule: Literal["learn_reward"] = "learn_reward"
    event: Optional[Literal["success", "failure", "end"]] = None
    value: Expr


class LearnValue(Node):
    """`rate`, `episodes` and `success`: one keyword, one expression."""

    rule: Literal["learn_value"] = "learn_value"

    key: Literal["rate", "episodes", "success"]
    value: Expr


class LearnHorizon(Node):
    rule: Literal["learn_horizon"] = "learn_horizon"
    value: Expr
    fixed: bool = False


class NoiseScale(Node):
    rule: Literal["noise_scale"] = "noise_scale"
    value: Expr


class NoiseDecay(Node):
    rule: Literal["noise_decay"] = "noise_decay"
    final: Expr
    steps: Expr


class LearnNoise(Node):
    rule: Literal["learn_noise"] = "learn_noise"
    kind: Literal["gaussian", "ornstein_uhlenbeck"]
    args: tuple[Kwarg, ...]
    scale: Optional[NoiseScale] = None
    decay: Optional[NoiseDecay] = None


class LearnCurriculum(Node):
    rule: Literal["learn_curriculum"] = "learn_curriculum"
    target: Dotted
    start: Expr
    stop: Expr
    step: Expr
    raise_at: Expr
    lower_at: Expr


class HyperList(Node):
    rule: Literal["hyper_list"] = "hyper_list"
    items: tuple[Expr, ...]


class HyperString(Node):
    rule: Literal["hyper_string"] = "hyper_string"
    value: str


class HyperEntry(Node):
    rule: Literal["hyper_entry"] = "hyper_entry"
    name: Ident
    value: Union[Expr, HyperList, HyperString]


class LearnHyper(Node):
    rule: Literal["learn_hyper"] = "learn_hyper"
    entries: tuple[HyperEntry, ...]


class LearnPolicy(Node):
    rule: Literal["learn_policy"] = "learn_policy"
    path: str
    path_span: Span


LearnItem = Union[
    LearnAlgorithm, LearnObserve, LearnReward, LearnValue, LearnHorizon,
    LearnNoise, LearnCurriculum, LearnHyper, LearnPolicy,
]


class Learn(Node):
    rule: Literal["learn"] = "learn"
    items: tuple[LearnItem, ...]


PrimItem = Union[FrameUse, AxisLine, StiffnessLine, SpeedLine, ToolLine, Transition, Learn]


class Primitive(Node):
    rule: Literal["primitive"] = "primitive"
    name: Ident
    adaptive: bool
    description: Optional[str] = None
    items: tuple[PrimItem, ...]


class CallBranch(Node):
    rule: Literal["call_branch"] = "call_branch"
    outcome: Literal["success", "failure"]
    target: Target


class CallState(Node):
    rule: Literal["call_state"] = "call_state"
    name: Ident
    branches: tuple[CallBranch, ...]


SkillItem = Union[
    WorldBuiltin, WorldFile, Param, Signal, StartDecl, FrameDecl, Trajectory, Use,
    Limits, Randomize, Defaults, Verify, Primitive, CallState,
]


class Skill(Node):
    rule: Literal["skill"] = "skill"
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

