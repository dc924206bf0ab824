"""Text to syntax nodes: the lark LALR parser and its transformer (no checking here)."""

from __future__ import annotations

import functools
import math
from importlib import resources
from typing import Optional

from lark import Lark, Token, Transformer, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from amp_dsl.lang import nodes as n
from amp_dsl.lang.diagnostics import Diagnostic, one_of

GRAMMAR_PACKAGE = "amp_dsl.grammars"
GRAMMAR_FILE = "mpnet.lark"


def grammar_text() -> str:
    """The grammar as shipped inside the installed package."""
    return resources.files(GRAMMAR_PACKAGE).joinpath(GRAMMAR_FILE).read_text(encoding="utf-8")


@functools.lru_cache(maxsize=1)
def _lark() -> Lark:
    return Lark(
        grammar_text(),
        parser="lalr",
        propagate_positions=True,
        maybe_placeholders=True,
        cache=True,
    )


def _span_of_token(tok: Token) -> n.Span:
    return n.Span(line=tok.line, column=tok.column, end_line=tok.end_line, end_column=tok.end_column)


def _span(meta) -> n.Span:
    return n.Span(line=meta.line, column=meta.column, end_line=meta.end_line, end_column=meta.end_column)


def _ident(tok: Token) -> n.Ident:
    return n.Ident(span=_span_of_token(tok), name=str(tok))


def _unquote(tok: Token) -> str:
    body = str(tok)[1:-1]
    out, i = [], 0
    while i < len(body):
        ch = body[i]
        if ch == "\\" and i + 1 < len(body):
            out.append(body[i + 1])
            i += 2
        else:
            out.append(ch)
            i += 1
    return "".join(out)


class NonFiniteNumber(Exception):
    def __init__(self, token: Token):
        self.token = token


def _kwargs(items) -> tuple[n.Kwarg, ...]:
    return tuple(k for k in items if isinstance(k, n.Kwarg))


@v_args(meta=True)
class _Build(Transformer):
    """Builds nodes only: no validation, no lookups."""

    # ---- expressions
    def number(self, meta, c):
        num, unit = c[0], (c[1] if len(c) > 1 else None)
        if not math.isfinite(float(num)):
            raise NonFiniteNumber(num)
        return n.Number(
            span=_span(meta), text=str(num),
            unit=str(unit) if unit is not None else None,
            unit_span=_span_of_token(unit) if unit is not None else None,
        )

    def name(self, meta, c):
        return n.Name(span=_span(meta), parts=tuple(str(t) for t in c))

    def call_expr(self, meta, c):
        fn = c[0]
        args, attrs = [], []
        for item in c[1:]:
            if isinstance(item, Token):
                attrs.append(str(item))
            elif item is not None:
                args.append(item)
        return n.Call(span=_span(meta), function=str(fn), function_span=_span_of_token(fn),
                      args=tuple(args), attrs=tuple(attrs))

    def paren(self, meta, c):
        return c[0]

    def true(self, meta, c):
        return n.Boolean(span=_span(meta), value=True)

    def false(self, meta, c):
        return n.Boolean(span=_span(meta), value=False)

    def negate(self, meta, c):
        return n.Negate(span=_span(meta), operand=c[0])

    def binary(self, meta, c):
        return n.Binary(span=_span(meta), op=str(c[1]), left=c[0], right=c[2])

    def compare(self, meta, c):
        return n.Compare(span=_span(meta), operands=tuple(c[0::2]), ops=tuple(str(t) for t in c[1::2]))

    def or_op(self, meta, c):
        return n.Logic(span=_span(meta), op="or", left=c[0], right=c[1])

    def and_op(self, meta, c):
        return n.Logic(span=_span(meta), op="and", left=c[0], right=c[1])

    def not_op(self, meta, c):
        return n.Not(span=_span(meta), operand=c[0])

    # ---- small pieces
    def kwarg(self, meta, c):
        return n.Kwarg(span=_span(meta), name=_ident(c[0]), value=c[1])

    def triple(self, meta, c):
        return n.Triple(span=_span(meta), items=tuple(c))

    def dotted(self, meta, c):
        return n.Dotted(span=_span(meta), parts=tuple(str(t) for t in c))

    def axes(self, meta, c):
        return tuple(_ident(t) for t in c)

    def target_state(self, meta, c):
        return n.Target(span=_span(meta), kind="state", name=str(c[0]))

    def target_success(self, meta, c):
        return n.Target(span=_span(meta), kind="success")

    def target_failure(self, meta, c):
        reason = _unquote(c[0]) if c and c[0] is not None else None
        return n.Target(span=_span(meta), kind="failure", reason=reason)

    def _keyword(self, meta, c):
        return str(c[0])

    limit_kind = distribution = adaptive = tracking = tool_action = _keyword
    setpoint_kind = outcome = reward_event = fixed = _keyword

    # ---- skill level
    def start(self, meta, c):
        return c[0]

    def skill(self, meta, c):
        desc = _unquote(c[1]) if len(c) > 1 and isinstance(c[1], Token) else None
        items = tuple(x for x in c[1:] if not isinstance(x, Token))
        return n.Skill(span=_span(meta), name=_ident(c[0]), description=desc, items=items)

    def world_builtin(self, meta, c):
        return n.WorldBuiltin(span=_span(meta), name=_ident(c[0]), args=_kwargs(c[1:]),
                              has_parens=len(c) > 1)

    def world_file(self, meta, c):
        return n.WorldFile(span=_span(meta), path=_unquote(c[0]), path_span=_span_of_token(c[0]))

    def param(self, meta, c):
        return n.Param(span=_span(meta), name=_ident(c[0]), value=c[1])

    def signal(self, meta, c):
        return n.Signal(span=_span(meta), name=_ident(c[0]), value=c[1])

    def start_decl(self, meta, c):
        return n.StartDecl(span=_span(meta), name=_ident(c[0]))

    def _ref(self, kind, meta, c):
        site = _ident(c[1]) if len(c) > 1 and c[1] is not None else None
        return n.FrameRef(span=_span(meta), kind=kind, name=_ident(c[0]), site=site)

    def ref_frame(self, meta, c):
        return self._ref("frame", meta, c)

    def ref_object(self, meta, c):
        return self._ref("object", meta, c)

    def ref_truth(self, meta, c):
        return self._ref("truth", meta, c)

    def frame_offset(self, meta, c):
        return ("offset", c[0])

    def frame_rotate(self, meta, c):
        return ("rotate", c[0])

    def frame_decl(self, meta, c):
        extra = dict(x for x in c[2:] if isinstance(x, tuple))
        return n.FrameDecl(span=_span(meta), name=_ident(c[0]), ref=c[1],
                           offset=extra.get("offset"), rotate=extra.get("rotate"))

    def traj_relative(self, meta, c):
        return n.TrajOption(span=_span(meta), kind="relative", frame=_ident(c[0]))

    def traj_via_auto(self, meta, c):
        return n.TrajOption(span=_span(meta), kind="via_auto")

    def traj_via_at(self, meta, c):
        return n.TrajOption(span=_span(meta), kind="via_at", values=tuple(c))

    def traj_kernels(self, meta, c):
        return n.TrajOption(span=_span(meta), kind="kernels", values=(c[0],))

    def trajectory(self, meta, c):
        return n.Trajectory(span=_span(meta), name=_ident(c[0]), path=_unquote(c[1]),
                            path_span=_span_of_token(c[1]), options=tuple(c[2:]))

    def use(self, meta, c):
        return n.Use(span=_span(meta), name=_ident(c[0]), path=_unquote(c[1]),
                     path_span=_span_of_token(c[1]), args=_kwargs(c[2:]), has_with=len(c) > 2)

    def limit_value(self, meta, c):
        return n.Limit(span=_span(meta), kind=c[0], value=c[1])

    def limit_workspace(self, meta, c):
        return n.WorkspaceLimit(span=_span(meta), low=c[0], high=c[1])

    def limits(self, meta, c):
        return n.Limits(span=_span(meta), entries=tuple(c))

    def random_entry(self, meta, c):
        args = tuple(x for x in c[2:] if x is not None)
        return n.RandomEntry(span=_span(meta), target=c[0], distribution=c[1], args=args)

    def randomize(self, meta, c):
        return n.Randomize(span=_span(meta), entries=tuple(c))

    def defaults(self, meta, c):
        return n.Defaults(span=_span(meta), items=tuple(c))

    def _verify(kind):
        def build(self, meta, c):
            return n.VerifyItem(span=_span(meta), kind=kind, value=c[0])
        return build

    verify_runs = _verify("runs")
    verify_success = _verify("success")
    verify_duration = _verify("duration")
    verify_peak_force = _verify("peak_force")

    def verify(self, meta, c):
        return n.Verify(span=_span(meta), items=tuple(c))

    # ---- primitives
    def primitive(self, meta, c):
        adaptive = c[0] == "adaptive" and not isinstance(c[0], Token)
        name = c[1] if adaptive else c[0]
        rest = c[2:] if adaptive else c[1:]
        desc = None
        if rest and isinstance(rest[0], Token) and rest[0].type == "STRING":
            desc, rest = _unquote(rest[0]), rest[1:]
        return n.Primitive(span=_span(meta), name=_ident(name), adaptive=adaptive,
                           description=desc, items=tuple(rest))

    def frame_use(self, meta, c):
        return n.FrameUse(span=_span(meta), name=_ident(c[0]), tracking=c[1] if len(c) > 1 else None)

    def axis_line(self, meta, c):
        return n.AxisLine(span=_span(meta), axes=c[0], setpoint=c[1])

    def stiffness_line(self, meta, c):
        return n.StiffnessLine(span=_span(meta), axes=c[0], value=c[1])

    def tool_line(self, meta, c):
        return n.ToolLine(span=_span(meta), action=c[0])

    def until_line(self, meta, c):
        return n.Transition(span=_span(meta), kind="until", condition=c[0], target=c[1])

    def timeout_line(self, meta, c):
        return n.Transition(span=_span(meta), kind="timeout", condition=c[0], target=c[1])

    def range(self, meta, c):
        unit = c[2] if len(c) > 2 else None
        return n.Range(span=_span(meta), low=c[0], high=c[1],
                       unit=str(unit) if unit is not None else None,
                       unit_span=_span_of_token(unit) if unit is not None else None)

    def _traj(self, a, b):
        return n.Dotted(span=_span_of_token(a).cover(_span_of_token(b)), parts=(str(a), str(b)))

    def fixed_setpoint(self, meta, c):
        return n.Setpoint(span=_span(meta), kind="fixed", mode=c[0], value=c[1])

    def follow_setpoint(self, meta, c):
        return n.Setpoint(span=_span(meta), kind="follow", trajectory=self._traj(c[0], c[1]))

    def learned_setpoint(self, meta, c):
        return n.Setpoint(span=_span(meta), kind="learned", mode=c[0], range=c[1])

    def step_setpoint(self, meta, c):
        return n.Setpoint(span=_span(meta), kind="step", range=c[0])

    def residual_setpoint(self, meta, c):
        return n.Setpoint(span=_span(meta), kind="residual", mode=c[0], value=c[1],
                          residual_mode=c[2], range=c[3])

    def residual_follow_setpoint(self, meta, c):
        return n.Setpoint(span=_span(meta), kind="residual_follow",
                          trajectory=self._traj(c[0], c[1]), residual_mode=c[2], range=c[3])

    def call_branch(self, meta, c):
        return n.CallBranch(span=_span(meta), outcome=c[0], target=c[1])

    def call(self, meta, c):
        return n.CallState(span=_span(meta), name=_ident(c[0]), branches=tuple(c[1:]))

    # ---- learn
    def learn(self, meta, c):
        return n.Learn(span=_span(meta), items=tuple(c))

    def learn_algorithm(self, meta, c):
        return n.LearnAlgorithm(span=_span(meta), name=_ident(c[0]))

    def learn_observe(self, meta, c):
        return n.LearnObserve(span=_span(meta), values=tuple(c))

    def learn_reward(self, meta, c):
        return n.LearnReward(span=_span(meta), value=c[0])

    def learn_reward_on(self, meta, c):
        return n.LearnReward(span=_span(meta), event=c[0], value=c[1])

    def _learn_value(key):
        def build(self, meta, c):
            return n.LearnValue(span=_span(meta), key=key, value=c[0])
        return build

    learn_rate = _learn_value("rate")
    learn_episodes = _learn_value("episodes")
    learn_success = _learn_value("success")

    def learn_horizon(self, meta, c):
        return n.LearnHorizon(span=_span(meta), value=c[0], fixed=len(c) > 1 and c[1] is not None)

    def learn_noise_gaussian(self, meta, c):
        std = n.Kwarg(span=c[0].span, name=n.Ident(span=c[0].span, name="std"), value=c[0])
        return n.LearnNoise(span=_span(meta), kind="gaussian", args=(std,))

    def learn_noise_ou(self, meta, c):
        return n.LearnNoise(span=_span(meta), kind="ornstein_uhlenbeck", args=tuple(c))

    def learn_curriculum(self, meta, c):
        return n.LearnCurriculum(span=_span(meta), target=c[0], start=c[1], stop=c[2],
                                 step=c[3], raise_at=c[4], lower_at=c[5])

    def hyper_entry(self, meta, c):
        return n.HyperEntry(span=_span(meta), name=_ident(c[0]), value=c[1])

    def hyper_list(self, meta, c):
        return n.HyperList(span=_span(meta), items=tuple(x for x in c if x is not None))

    def hyper_string(self, meta, c):
        return n.HyperString(span=_span(meta), value=_unquote(c[0]))

    def learn_hyper(self, meta, c):
        return n.LearnHyper(span=_span(meta), entries=tuple(x for x in c if x is not None))

    def learn_policy(self, meta, c):
        return n.LearnPolicy(span=_span(meta), path=_unquote(c[0]))


_TOKEN_WORDS = {
    "NAME": "a name",
    "NUMBER": "a number",
    "STRING": 'a "string"',
    "UNIT": "a unit",
    "$END": "the end of the file",
}


def _describe_terminal(name: str) -> str:
    if name in _TOKEN_WORDS:
        return _TOKEN_WORDS[name]
    for term in _lark().terminals:
        if term.name == name:
            if term.pattern.type == "str":
                return f"`{term.pattern.value}`"
            return name.lower()
    return name.lower()


def _expected(names) -> str:
    words = sorted({_describe_terminal(t) for t in names})
    if len(words) > 12:
        words = words[:12] + ["..."]
    return one_of(words, quote=False)


def _token_text(tok: Token) -> str:
    if tok.type == "$END":
        return "the end of the file"
    return f"`{tok}`"


def _syntax_diagnostic(path: str, error: UnexpectedInput, text: str) -> Diagnostic:
    line = max(getattr(error, "line", 1) or 1, 1)
    column = max(getattr(error, "column", 1) or 1, 1)
    if isinstance(error, UnexpectedToken):
        tok = error.token
        if tok.type == "$END":
            lines = text.splitlines() or [""]
            line, column = len(lines), len(lines[-1]) + 1
            span = n.Span(line=line, column=column, end_line=line, end_column=column + 1)
        else:
            span = _span_of_token(tok)
        message = f"unexpected {_token_text(tok)}; expected {_expected(error.expected)}"
    elif isinstance(error, UnexpectedCharacters):
        char = text[error.pos_in_stream] if error.pos_in_stream < len(text) else ""
        span = n.Span(line=line, column=column, end_line=line, end_column=column + 1)
        message = f"unexpected character {char!r}; expected {_expected(error.allowed)}"
    elif isinstance(error, UnexpectedEOF):
        lines = text.splitlines() or [""]
        line, column = len(lines), len(lines[-1]) + 1
        span = n.Span(line=line, column=column, end_line=line, end_column=column + 1)
        message = f"unexpected end of file; expected {_expected(error.expected)}"
    else:  # pragma: no cover - lark has no other UnexpectedInput kinds
        span = n.Span(line=line, column=column, end_line=line, end_column=column + 1)
        message = str(error).splitlines()[0]
    return Diagnostic(path, span, "E001", message)


def parse(text: str, path: str = "<string>") -> tuple[Optional[n.SourceFile], list[Diagnostic]]:
    """Parse skill text; on a syntax error return no tree and one E001."""
    comments: list[n.Comment] = []
    if not text.strip():
        span = n.Span(line=1, column=1, end_line=1, end_column=1)
        return None, [Diagnostic(path, span, "E001", "the file is empty; a skill file starts with `skill NAME {`")]
    try:
        tree = _lark().parse(text)
    except UnexpectedInput as error:
        return None, [_syntax_diagnostic(path, error, text)]
    try:
        skill = _Build().transform(tree)
    except Exception as error:  # lark wraps transformer errors in VisitError
        inner = getattr(error, "orig_exc", error)
        if isinstance(inner, NonFiniteNumber):
            tok = inner.token
            return None, [Diagnostic(path, _span_of_token(tok), "E001",
                                     f"number `{tok}` is too large to represent")]
        raise
    comments = _comments(text)
    return n.SourceFile(skill=skill, comments=tuple(comments)), []


def _comments(text: str) -> list[n.Comment]:
    """Comments with their positions, found with the grammar's own lexer."""
    out = []
    for tok in _lark().lex(text, dont_ignore=True):
        if tok.type == "COMMENT":
            out.append(n.Comment(line=tok.line, column=tok.column, text=str(tok)))
    return out


def parse_expression(text: str) -> Optional[n.Expr]:
    """Parse one expression (a `--set` value, a world-file quantity); None if it is not one."""
    wrapped = f"skill _ {{ param _ = {text}\n}}"
    source, diagnostics = parse(wrapped)
    if source is None or len(source.skill.items) != 1:
        return None
    return source.skill.items[0].value
