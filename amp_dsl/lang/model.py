"""The checked model: names resolved, defaults applied, quantities in SI floats, spans kept.

Everything downstream of the checker (graph, runtime, learning) reads
this model and never the syntax nodes; references between declarations are
validated keys of the model's own dictionaries.
"""

from __future__ import annotations

from typing import Literal, Optional, Union

from amp_dsl.lang.frozen import Frozen
from amp_dsl.lang.nodes import Span

Axis = Literal["x", "y", "z", "a", "b", "c"]


class Model(Frozen):
    """Base of the checked model."""


# ---- expressions ------------------------------------------------------------------


class Const(Model):
    kind: Literal["const"] = "const"
    value: Union[bool, float]


class Sensor(Model):
    """A measured signal in a frame: `force`/`torque`/`pose`/`velocity` on one axis.

    `frame` None means the active primitive's task frame.
    """

    kind: Literal["sensor"] = "sensor"
    quantity: Literal["force", "torque", "pose", "velocity"]
    axis: Axis
    frame: Optional[str] = None


class FrameCoord(Model):
    """Coordinate of a declared or built-in frame's pose in world coordinates (m, rad)."""

    kind: Literal["frame_coord"] = "frame_coord"
    frame: str
    axis: Axis


class Clock(Model):
    kind: Literal["clock"] = "clock"
    which: Literal["time", "net_time", "steps"]


class GroundTruth(Model):
    """`contact_force_n`: the norm of the contact force on the held part, from the simulation (N)."""

    kind: Literal["ground_truth"] = "ground_truth"
    which: Literal["contact_force"] = "contact_force"


class Action(Model):
    kind: Literal["action"] = "action"
    axis: Axis


class ToolState(Model):
    kind: Literal["tool"] = "tool"
    which: Literal["done", "closed"]


class TrajState(Model):
    kind: Literal["trajectory"] = "trajectory"
    trajectory: str
    segment: Literal["transfer", "assembly"]
    which: Literal["phase", "done"]


class SignalRef(Model):
    kind: Literal["signal"] = "signal"
    name: str
    expr: "Expr"


class Unary(Model):
    kind: Literal["unary"] = "unary"
    op: Literal["-", "not"]
    operand: "Expr"


class Arith(Model):
    kind: Literal["arith"] = "arith"
    op: Literal["+", "-", "*", "/"]
    left: "Expr"
    right: "Expr"


class Compare(Model):
    kind: Literal["compare"] = "compare"
    ops: tuple[str, ...]
    operands: tuple["Expr", ...]


class BoolOp(Model):
    kind: Literal["bool"] = "bool"
    op: Literal["and", "or"]
    left: "Expr"
    right: "Expr"


class Func(Model):
    """A pointwise function: abs min max norm exp log sin cos sqrt."""

    kind: Literal["func"] = "func"
    name: str
    args: tuple["Expr", ...]


class Window(Model):
    """A windowed function over the signal's history; `param` is seconds or, for lowpass, Hz."""

    kind: Literal["window"] = "window"
    name: Literal["mean", "max_over", "min_over", "change", "lowpass", "holds_for"]
    arg: "Expr"
    param: float


Expr = Union[Const, Sensor, FrameCoord, Clock, GroundTruth, Action, ToolState, TrajState, SignalRef,
             Unary, Arith, Compare, BoolOp, Func, Window]


class Expression(Model):
    """A checked expression with its canonical text, SI unit and source span."""

    expr: Expr
    text: str
    unit: str
    span: Span


# ---- declarations --------------------------------------------------------------------


class World(Model):
    """The world a skill runs in; `sites` are a world file's extra sites (object -> site -> x y z, m,
    in the object's frame), so that nothing downstream reads the file again."""

    name: str
    params: dict[str, Union[float, bool]]
    file: Optional[str] = None
    sites: dict[str, dict[str, tuple[float, float, float]]] = {}


class Param(Model):
    name: str
    value: float
    unit: str
    span: Span


class Frame(Model):
    """A declared frame: `ref` is world/base/tcp/frame (another frame)/object/truth."""

    name: str
    ref: Literal["world", "base", "tcp", "frame", "object", "truth"]
    parent: Optional[str] = None
    object: Optional[str] = None
    site: Optional[str] = None
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    span: Span


class Signal(Model):
    name: str
    value: Expression


#: the most shape-modulation kernels a trajectory takes: more than a demonstration's assembly samples make
#: the least-squares fit underdetermined, and the kernels' matrices grow with their square
MAX_KERNELS = 200


class Trajectory(Model):
    name: str
    path: str
    relative_to: Optional[str] = None
    via: Union[Literal["auto"], tuple[float, ...]] = "auto"
    kernels: int = 20
    span: Span


#: limits a collaborative cell would use for a skill that gives none (docs/language.md, "Limits")
DEFAULT_FORCE_LIMIT_N = 150.0
DEFAULT_TORQUE_LIMIT_NM = 15.0
DEFAULT_VELOCITY_LIMIT_M_S = 0.25  # ISO 10218-1's reduced speed, 250 mm/s
DEFAULT_TIME_LIMIT_S = 60.0


class Limits(Model):
    """The skill's limits as written (SI); None where the skill gives none."""

    force: Optional[float] = None
    torque: Optional[float] = None
    velocity: Optional[float] = None
    time: Optional[float] = None
    workspace: Optional[tuple[tuple[float, float, float], tuple[float, float, float]]] = None

    def with_defaults(self) -> "Limits":
        """These limits with every missing force, torque, velocity and time limit set to its default."""
        return Limits.make(
            force=DEFAULT_FORCE_LIMIT_N if self.force is None else self.force,
            torque=DEFAULT_TORQUE_LIMIT_NM if self.torque is None else self.torque,
            velocity=DEFAULT_VELOCITY_LIMIT_M_S if self.velocity is None else self.velocity,
            time=DEFAULT_TIME_LIMIT_S if self.time is None else self.time,
            workspace=self.workspace,
        )


class RandomEntry(Model):
    """`target` is ('start', axis), (object, axis) or (object, 'estimate', axis)."""

    target: str
    scope: Literal["start", "object", "estimate"]
    object: Optional[str] = None
    axis: Axis
    distribution: Literal["normal", "uniform"]
    args: tuple[float, float]
    span: Span


class Verify(Model):
    runs: int = 20
    success: Optional[float] = None
    duration: Optional[float] = None
    peak_force: Optional[float] = None
    span: Span


# ---- primitives ------------------------------------------------------------------------


class AxisCommand(Model):
    """One axis of a primitive. Learned axes carry `low`/`high` (SI) of `learned_mode`."""

    mode: Literal["position", "velocity", "force", "follow", "step"]
    value: Optional[Expression] = None
    trajectory: Optional[str] = None
    segment: Optional[Literal["transfer", "assembly"]] = None
    learned: bool = False
    residual: bool = False
    learned_mode: Optional[Literal["position", "velocity", "force", "step"]] = None
    low: Optional[float] = None
    high: Optional[float] = None
    unit: str
    learned_unit: Optional[str] = None  # SI unit of low/high; for a residual it differs from `unit`
    span: Span
    range_span: Optional[Span] = None  # where a learned axis's `in [LOW, HIGH]` is written


class Transition(Model):
    priority: int
    condition: Expression
    target: str  # a state name, "success" or "failure"
    reason: Optional[str] = None
    timeout: bool = False
    span: Span


class Noise(Model):
    """Off-policy exploration: `std` times `scale` times a factor that falls linearly from 1 to `final`
    over the first `decay_steps` environment steps (none when 0)."""

    kind: Literal["gaussian", "ornstein_uhlenbeck"]
    std: float = 0.1
    theta: float = 0.15
    scale: float = 1.0
    final: float = 1.0
    decay_steps: int = 0

    def factor(self, steps: int) -> float:
        """The schedule's factor after `steps` environment steps (the scale included)."""
        if self.decay_steps <= 0 or steps >= self.decay_steps:
            return self.scale * (self.final if self.decay_steps > 0 else 1.0)
        return self.scale * (1.0 + (self.final - 1.0) * steps / self.decay_steps)


class Curriculum(Model):
    target: str
    start: float
    stop: float
    step: float
    raise_at: float
    lower_at: float


class Learn(Model):
    algorithm: str
    observe: tuple[Expression, ...]
    reward: Expression
    reward_success: Optional[Expression] = None
    reward_failure: Optional[Expression] = None
    reward_end: Optional[Expression] = None
    rate: float = 10.0
    horizon: int = 50
    horizon_fixed: bool = False
    episodes: int = 500
    success: Optional[Expression] = None
    noise: Optional[Noise] = None
    curriculum: Optional[Curriculum] = None
    hyper: dict[str, Union[bool, float, str, tuple[float, ...]]] = {}
    net: tuple[int, ...] = (64, 64)
    normalize: bool = True
    policy: str
    span: Span
    rate_span: Optional[Span] = None  # where `rate` is written, if it is


class Primitive(Model):
    kind: Literal["primitive", "adaptive"]
    name: str
    description: Optional[str] = None
    frame: str
    tracking: Literal["fixed", "moving"]
    axes: dict[str, AxisCommand]
    stiffness: dict[str, float]
    #: axis -> how fast the controller may move it towards its position set-point, or a force axis through free
    #: space (m/s on x y z, rad/s on a b c); velocity axes, whose set-point is their speed, are left out (W109)
    speed: dict[str, float]
    tool: Optional[Literal["open", "close"]] = None
    transitions: tuple[Transition, ...]
    learn: Optional[Learn] = None
    span: Span
    speed_spans: dict[str, Span] = {}  # axis -> where its `speed` is written (in the primitive or `defaults`)

    @property
    def learned_axes(self) -> tuple[str, ...]:
        return tuple(a for a, cmd in self.axes.items() if cmd.learned)


class CallState(Model):
    kind: Literal["call"] = "call"
    name: str
    on_success: str = "success"
    on_failure: str = "failure"
    success_reason: Optional[str] = None
    failure_reason: Optional[str] = None
    span: Span


class GivenRead(Model):
    """A read of a param whose value is given from outside the file (a caller's `use ... with`), directly or
    through params defined by it: a caller's finding about a value that reads it names what it gave."""

    param: str  # the given param
    span: Span  # the read, in the skill's own file


class GivenValue(Model):
    """What one `use ... with` entry gave: the value as a finding names it, and the entry's line."""

    value: str  # as written, with what it comes to when that is not a plain quantity
    span: Span  # of the `with` entry


class Skill(Model):
    name: str
    description: Optional[str] = None
    file: str
    world: World
    params: dict[str, Param]
    frames: dict[str, Frame]
    signals: dict[str, Signal]
    trajectories: dict[str, Trajectory]
    uses: dict[str, "Skill"]
    limits: Limits
    randomize: tuple[RandomEntry, ...]
    verify: Optional[Verify] = None
    start: str
    states: dict[str, Union[Primitive, CallState]]
    span: Span
    given: tuple[GivenRead, ...] = ()
    #: use name -> param -> what this skill's `use ... with` gave it
    use_values: dict[str, dict[str, GivenValue]] = {}

