"""The checker's driver: runs every rule family over one skill and builds the checked model."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Optional

from amp_dsl.lang import files
from amp_dsl.lang import model as m
from amp_dsl.lang import nodes as n
from amp_dsl.lang.checker import declarations, flow, primitives
from amp_dsl.lang.checker.expressions import Context, ExpressionChecker, Info, Scope
from amp_dsl.lang.checker.given import Given, literal, read_within, sources, suffix
from amp_dsl.lang.checker.trajectories import check_trajectories
from amp_dsl.lang.diagnostics import Diagnostic, Reporter, did_you_mean
from amp_dsl.lang.printer import expression as expression_text
from amp_dsl.lang.units import Dim, quantity_text
from amp_dsl.lang.worlds import WorldSpec

#: the longest chain of `use` from the checked file (each level costs stack frames; real nets use two or three)
MAX_USE_DEPTH = 64


class UsageError(Exception):
    """A command-line mistake (exit 2), such as `--set` of an unknown param or the wrong dimension."""


@dataclass
class Override:
    """A param value given from outside the skill: `--set` or a caller's `use ... with`."""

    value: float
    dim: Dim
    text: str
    file: Optional[str] = None   # None: from the command line
    span: Optional[n.Span] = None
    literal: bool = True  # `text` is a plain quantity (as `--set` takes), not an expression of the caller's

    def given(self, param: str) -> Given:
        """This value as a finding at a read of `param` names it."""
        shown = self.text if self.literal else f"{self.text} = {quantity_text(self.value, self.dim)}"
        return Given(param, shown, "from --set" if self.file is None else f"given at {self.file}:{self.span.line}")

    def apply(self, ck: "SkillChecker", item: n.Param, dim: Dim, default: float) -> float:
        if self.dim == dim or (self.value == 0 and self.dim.is_dimensionless):
            return self.value
        message = (f"param `{item.name.name}` is {dim.describe()}, but `{self.text}` is {self.dim.describe()}")
        if self.file is None:
            raise UsageError(f"--set {item.name.name}={self.text}: {message}")
        ck.r.report("E030", self.span, message, file=self.file)
        ck.rejected.add(item.name.name)  # the default stands: findings do not name this value
        return default

    def unknown(self, ck: "SkillChecker", name: str, params: list[str]) -> None:
        message = f"skill `{ck.skill.name.name}` has no param `{name}`" + did_you_mean(name, params)
        if self.file is None:
            raise UsageError(f"--set {name}={self.text}: {message}")
        ck.r.report("E011", self.span, message, file=self.file)


#: load(path, overrides, stack) -> (checked model or None, diagnostics)
Loader = Callable[[Path, dict[str, Override], tuple[Path, ...]], tuple[Optional[m.Skill], list[Diagnostic]]]


@dataclass
class SkillChecker:
    skill: n.Skill
    path: str
    overrides: dict[str, Override] = field(default_factory=dict)
    loader: Optional[Loader] = None
    stack: tuple[Path, ...] = ()

    def __post_init__(self):
        self.r = Reporter(self.path)
        self.scope = Scope()
        self.expr = ExpressionChecker(self.r, self.scope)
        self.base_dir = declarations.skill_dir(self.path)
        self.world_spec: Optional[WorldSpec] = None
        self.world: Optional[m.World] = None
        self.params: dict[str, m.Param] = {}
        self.frames: dict[str, m.Frame] = {}
        self.signals: dict[str, m.Signal] = {}
        self.trajectories: dict[str, m.Trajectory] = {}
        self.uses: dict[str, m.Skill] = {}
        self.use_names: set[str] = set()
        self.duplicates: set[int] = set()  # ids of declarations reported as E010
        self.limits = m.Limits.make()
        self.randomize: list[m.RandomEntry] = []
        self.verify: Optional[m.Verify] = None
        self.start: Optional[str] = None
        self.states: dict[str, object] = {}
        self.transition_infos: dict[tuple[str, int], tuple[n.Transition, Info]] = {}
        self.state_names = {i.name.name for i in self.skill.items if isinstance(i, (n.Primitive, n.CallState))}
        self.rejected: set[str] = set()  # given params whose value was refused (E030): their defaults stand
        self.limit_spans: dict[str, n.Span] = {}  # limit kind or "workspace" -> where its value is written
        #: id of a used file's finding -> (the finding, the `use` it came through), for an editor showing this file
        self.through: dict[int, tuple[Diagnostic, n.Use]] = {}
        #: id of a finding -> (the finding, the params a caller's `with` gave that it reads), for the caller to name
        self.given_findings: dict[int, tuple[Diagnostic, tuple[str, ...]]] = {}
        self.use_values: dict[str, dict[str, m.GivenValue]] = {}  # use name -> what its `with` gave

    def _given_sources(self) -> dict[str, list[str]]:
        """Param -> the given params (whose values stand) that its value comes from."""
        params = [i for i in self.skill.items if isinstance(i, n.Param)]
        given = {name for name in self.overrides if name not in self.rejected}
        return sources(params, self.expr.param_reads, given) if given else {}

    def _name_given_values(self, came_from: dict[str, list[str]]) -> None:
        """A finding about a value that reads a param given by `--set` names that value: it is not in the file.
        One that reads a param a caller's `with` gave is kept in `given_findings`, for each caller to name
        its own value and line (the checked sub-skill is shared by the callers that give the same values)."""
        if not came_from:
            return
        named = []
        for d in self.r.diagnostics:
            names = read_within(self.r.spans_about(d), self.expr.param_reads, came_from) if d.file == self.path else []
            from_set = [name for name in names if self.overrides[name].file is None]
            if from_set:
                d = replace(d, message=d.message + suffix(self.overrides[name].given(name) for name in from_set))
            if len(from_set) < len(names):
                self.given_findings[id(d)] = (d, tuple(name for name in names if name not in from_set))
            named.append(d)
        self.r.diagnostics = named

    def transitions_text(self, t: n.Transition) -> str:
        text = self.expr.text(t.condition)
        return f"time >= {text}" if t.kind == "timeout" else text

    def run(self) -> tuple[Optional[m.Skill], list[Diagnostic]]:
        declarations.collect_names(self)
        declarations.check_world(self)
        declarations.check_params(self)
        declarations.check_frames(self)
        declarations.prepare_signals(self)
        check_trajectories(self)
        self._check_uses()
        declarations.check_limits(self)
        declarations.check_randomize(self)
        declarations.check_verify(self)
        defaults = primitives.check_defaults(self)
        for item in self.skill.items:
            if isinstance(item, n.Primitive):
                state = primitives.check_primitive(self, item, defaults)
            elif isinstance(item, n.CallState):
                state = primitives.check_call(self, item)
            else:
                continue
            if state is not None and item.name.name not in self.states:
                self.states[item.name.name] = state
        flow.check_start(self)
        flow.check_stop_conditions(self)
        flow.check_reachability(self)
        flow.check_unused(self)
        declarations.place_param_misreads(self)
        came_from = self._given_sources()  # the checks are done: what reads what is known
        self._name_given_values(came_from)
        if self.r.has_errors or self.world is None or self.start is None:
            return None, self.r.diagnostics
        return m.Skill.make(
            name=self.skill.name.name, description=self.skill.description, file=self.path, world=self.world,
            params=self.params, frames=self.frames, signals=self.signals, trajectories=self.trajectories,
            uses=self.uses, limits=self.limits, randomize=tuple(self.randomize), verify=self.verify,
            start=self.start, states=self.states, span=self.skill.span, given=self._given_reads(came_from),
            use_values=self.use_values,
        ), self.r.diagnostics

    def _given_reads(self, came_from: dict[str, list[str]]) -> tuple[m.GivenRead, ...]:
        """The reads of params whose values a caller's `use ... with` gave, for the caller's findings about
        this skill."""
        reads = self.expr.param_reads
        return tuple(sorted((m.GivenRead(param=source, span=read) for name, found in came_from.items()
                             for source in found if self.overrides[source].file is not None
                             for read in reads.get(name, ())), key=lambda g: (g.span.line, g.span.column, g.param)))

    def _check_uses(self) -> None:
        for item in (i for i in self.skill.items if isinstance(i, n.Use)):
            name = item.name.name
            if name in self.use_names:
                self.r.report("E010", item.name.span, f"`use {name}` is declared twice; "
                              "to call a skill from two places, use it under two names")
                continue
            self.use_names.add(name)
            path = self._used_path(item)
            if path is None:
                continue
            overrides, given = {}, set()
            for kw in item.args:
                if kw.name.name in given:
                    self.r.report("E010", kw.name.span, f"`{kw.name.name}` is given twice")
                    continue
                given.add(kw.name.name)
                info = self.expr.check(kw.value, Context())
                value = self.expr.constant(kw.value, info, f"`{kw.name.name}`")
                if value is not None:
                    overrides[kw.name.name] = Override(value, info.dim, expression_text(kw.value),
                                                       file=self.path, span=kw.span, literal=literal(kw.value))
            self.use_values[name] = {param: m.GivenValue(value=o.given(param).value, span=o.span)
                                     for param, o in overrides.items()}
            if self.loader is None:
                continue
            sub, diagnostics = self.loader(path, overrides, self.stack)
            self.r.extend(diagnostics)
            for d in diagnostics:  # a finding met through two uses stays at the first
                self.through.setdefault(id(d), (d, item))
            if sub is None:
                continue
            if self.world is not None and sub.world.name != self.world.name:
                self.r.report("E060", item.span, f"`{item.path}` runs in world `{sub.world.name}`, but this skill "
                              f"runs in `{self.world.name}`; a used skill must name the same world")
                continue
            self.uses[name] = sub


    def _used_path(self, item: n.Use) -> Optional[Path]:
        """The resolved file of a `use`, or None after E002 (unreadable) or E080 (a cycle, a chain too deep)."""
        try:
            path = files.resolved(self.base_dir / item.path)
        except files.FileProblem as error:
            self.r.report("E002", item.path_span, f"used skill file `{item.path}` {error}")
            return None
        if path in self.stack:
            chain = " -> ".join(p.name for p in self.stack[self.stack.index(path):] + (path,))
            self.r.report("E080", item.path_span, f"`use` cycle: {chain}")
            return None
        if len(self.stack) >= MAX_USE_DEPTH:
            self.r.report("E080", item.path_span, f"the chain of `use` starting at `{self.stack[0].name}` is more "
                          f"than {MAX_USE_DEPTH} files deep; flatten it by using the deeper skills directly")
            return None
        reason = files.problem(path)
        if reason is not None and path in getattr(self.loader, "texts", {}):  # an editor's buffer, not yet saved
            return path
        if reason == "does not exist":
            self.r.report("E002", item.path_span, f"used skill file `{item.path}` does not exist "
                          "(paths are relative to this skill's folder)")
            return None
        if reason is not None:
            self.r.report("E002", item.path_span, f"used skill file `{item.path}` {reason}")
            return None
        return path


def check(source: n.SourceFile, path: str, overrides: Optional[dict[str, Override]] = None,
          loader: Optional[Loader] = None, stack: tuple[Path, ...] = ()) -> tuple[Optional[m.Skill], list[Diagnostic]]:
    """Check one parsed skill: (model, diagnostics); the model is None when there is an error."""
    return SkillChecker(source.skill, path, overrides or {}, loader, stack).run()
