"""`amp-run fmt`: canonical layout of a parsed skill, comments and blank lines kept."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Optional

from amp_dsl.lang import nodes as n
from amp_dsl.lang.lexer import source_lines
from amp_dsl.lang.printer import expression as ex
from amp_dsl.lang.units import UNITS

INDENT = "    "
MAX_WIDTH = 88


def _string(value: str) -> str:
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


@dataclass
class Unit:
    """Printed lines standing for source lines `start`..`end`; a block has children and a closing line,
    and may have a one-line form (`fold`), printed instead when no comment lies inside it."""

    start: int
    end: int
    lines: list[str]
    children: Optional[list["Unit"]] = None
    close: str = "}"
    fold: Optional[str] = None


def _leaf(node: n.Node, *lines: str) -> Unit:
    return Unit(node.span.line, node.span.end_line, list(lines))


def _block(node: n.Node, header: str, children: list[Unit]) -> Unit:
    return Unit(node.span.line, node.span.end_line, [header + " {"], children)


def _kwargs(args) -> str:
    return ", ".join(f"{k.name.name} = {ex(k.value)}" for k in args)


def _triple(t: n.Triple) -> str:
    return "(" + ", ".join(ex(i) for i in t.items) + ")"


def _target(t: n.Target) -> str:
    if t.kind == "state":
        return t.name
    if t.kind == "failure" and t.reason is not None:
        return f"failure {_string(t.reason)}"
    return t.kind


def _range(r: n.Range) -> str:
    return f"[{ex(r.low)}, {ex(r.high)}]" + (f" {r.unit}" if r.unit else "")


def _ends_in_bare_number(node: n.Expr) -> bool:
    """Whether the printed expression ends with a number without a unit (so a unit could attach to it)."""
    while isinstance(node, (n.Binary, n.Logic, n.Compare, n.Negate, n.Not)):
        node = node.operands[-1] if isinstance(node, n.Compare) else getattr(node, "right", None) or node.operand
    return isinstance(node, n.Number) and node.unit is None


def _value(node: n.Expr, guard: bool) -> str:
    """An expression ending a statement; `guard`: the next line starts with a unit-like word (an axis
    named `mm`), which would be read as the unit of a trailing bare number, so keep it apart."""
    text = ex(node)
    return f"({text})" if guard and _ends_in_bare_number(node) else text


def _not_read_as(keyword: str, text: str) -> str:
    """An expression printed where the grammar also takes `keyword` (`position in [...]`, `reward on
    ...`): in brackets when it begins with a name spelled so, which would be read as the keyword."""
    return f"({text})" if re.match(rf"{keyword}(?![A-Za-z0-9_])", text) else text


def _starts_with_unit(item) -> bool:
    return isinstance(item, n.AxisLine) and bool(item.axes) and item.axes[0].name in UNITS


def _setpoint(s: n.Setpoint, guard: bool = False) -> str:
    if s.kind == "fixed":
        return f"{s.mode} {_not_read_as('in', _value(s.value, guard))}"
    if s.kind == "follow":
        return f"follow {s.trajectory.dotted}"
    if s.kind == "learned":
        return f"{s.mode} in {_range(s.range)}"
    if s.kind == "step":
        return f"step in {_range(s.range)}"
    if s.kind == "residual":
        base = f"{s.mode} {_not_read_as('in', ex(s.value))}"
    else:
        base = f"follow {s.trajectory.dotted}"
    return f"{base} with residual {s.residual_mode} in {_range(s.range)}"


def _axes(axes) -> str:
    return ", ".join(a.name for a in axes)


def _wrapped(head: str, parts: list[str], indent: str, sep: str = ", ") -> list[str]:
    """`head` + parts on one line, or continued under an 8-space hanging indent."""
    one = head + sep.join(parts)
    if len(indent) + len(one) <= MAX_WIDTH:
        return [one]
    lines, current = [], head
    for i, part in enumerate(parts):
        piece = part + (sep.rstrip() if i < len(parts) - 1 else "")
        if current.strip() and len(indent) + len(current) + len(piece) > MAX_WIDTH and current != head:
            lines.append(current.rstrip())
            current = INDENT * 2 + piece + " "
        else:
            current += piece + " "
    lines.append(current.rstrip())
    return lines


def _learn_item(item, indent: str) -> Unit:
    if isinstance(item, n.LearnAlgorithm):
        return _leaf(item, f"algorithm {item.name.name}")
    if isinstance(item, n.LearnObserve):
        return _leaf(item, *_wrapped("observe ", [ex(v) for v in item.values], indent))
    if isinstance(item, n.LearnReward):
        if item.event is None:
            return _leaf(item, "reward " + _not_read_as("on", ex(item.value)))
        return _leaf(item, f"reward on {item.event} {ex(item.value)}")
    if isinstance(item, n.LearnValue):
        return _leaf(item, f"{item.key} {ex(item.value)}")
    if isinstance(item, n.LearnHorizon):
        return _leaf(item, f"horizon {ex(item.value)}" + (" fixed" if item.fixed else ""))
    if isinstance(item, n.LearnNoise):
        head = (f"noise gaussian({ex(item.args[0].value)})" if item.kind == "gaussian"
                else f"noise ornstein_uhlenbeck({_kwargs(item.args)})")
        scale = f" scale {ex(item.scale.value)}" if item.scale is not None else ""
        decay = (f" decay to {ex(item.decay.final)} over {ex(item.decay.steps)} steps"
                 if item.decay is not None else "")
        return _leaf(item, head + scale + decay)
    if isinstance(item, n.LearnCurriculum):
        head = (f"curriculum {item.target.dotted} from {ex(item.start)} to {ex(item.stop)} "
                f"step {ex(item.step)}")
        tail = f"raise when success >= {ex(item.raise_at)} lower when success <= {ex(item.lower_at)}"
        if len(indent) + len(head) + 1 + len(tail) <= MAX_WIDTH:
            return _leaf(item, head + " " + tail)
        return _leaf(item, head, INDENT + tail)
    if isinstance(item, n.LearnHyper):
        if not item.entries:
            return Unit(item.span.line, item.span.end_line, ["hyper {"], [], fold="hyper { }")
        entries = [f"{e.name.name} = {_hyper_value(e.value)}" for e in item.entries]
        one = "hyper { " + ", ".join(entries) + " }"
        texts = [text + "," for text in entries[:-1]] + entries[-1:]
        return Unit(item.span.line, item.span.end_line, ["hyper {"],
                    [_leaf(e, text) for e, text in zip(item.entries, texts)],
                    fold=one if len(indent) + len(one) <= MAX_WIDTH else None)
    if isinstance(item, n.LearnPolicy):
        return _leaf(item, f"policy {_string(item.path)}")
    raise TypeError(type(item).__name__)


def _hyper_value(v) -> str:
    if isinstance(v, n.HyperList):
        return "[" + ", ".join(ex(i) for i in v.items) + "]"
    return _string(v.value) if isinstance(v, n.HyperString) else ex(v)


def _prim_items(items, indent: str) -> list[Unit]:
    return [_prim_item(item, indent, i + 1 < len(items) and _starts_with_unit(items[i + 1]))
            for i, item in enumerate(items)]


def _prim_item(item, indent: str, guard: bool = False) -> Unit:
    if isinstance(item, n.FrameUse):
        return _leaf(item, f"frame {item.name.name}" + (f" {item.tracking}" if item.tracking else ""))
    if isinstance(item, n.AxisLine):
        return _leaf(item, f"{_axes(item.axes)}: {_setpoint(item.setpoint, guard)}")
    if isinstance(item, n.AxisValueLine):
        return _leaf(item, f"{item.keyword} {_axes(item.axes)}: {_value(item.value, guard)}")
    if isinstance(item, n.ToolLine):
        return _leaf(item, f"tool {item.action}")
    if isinstance(item, n.Transition):
        return _leaf(item, f"{item.kind} {ex(item.condition)} -> {_target(item.target)}")
    if isinstance(item, n.Learn):
        inner = indent + INDENT
        return _block(item, "learn", [_learn_item(i, inner) for i in item.items])
    raise TypeError(type(item).__name__)


def _skill_item(item, indent: str) -> Unit:
    inner = indent + INDENT
    if isinstance(item, n.WorldBuiltin):
        args = f"({_kwargs(item.args)})" if item.args else ""
        return _leaf(item, f"world {item.name.name}{args}")
    if isinstance(item, n.WorldFile):
        return _leaf(item, f"world {_string(item.path)}")
    if isinstance(item, (n.Param, n.Signal)):
        word = "param" if isinstance(item, n.Param) else "signal"
        return _leaf(item, f"{word} {item.name.name} = {ex(item.value)}")
    if isinstance(item, n.StartDecl):
        return _leaf(item, f"start {item.name.name}")
    if isinstance(item, n.FrameDecl):
        ref = item.ref
        text = ref.name.name if ref.kind == "frame" else f"{ref.kind} {ref.name.name}"
        if ref.site is not None:
            text += f".{ref.site.name}"
        if item.offset is not None:
            text += f" offset {_triple(item.offset)}"
        if item.rotate is not None:
            text += f" rotate {_triple(item.rotate)}"
        return _leaf(item, f"frame {item.name.name} = {text}")
    if isinstance(item, n.Trajectory):
        children = []
        for o in item.options:
            if o.kind == "relative":
                children.append(_leaf(o, f"relative to {o.frame.name}"))
            elif o.kind == "via_auto":
                children.append(_leaf(o, "via auto"))
            elif o.kind == "via_at":
                children.append(_leaf(o, "via at " + ", ".join(ex(v) for v in o.values)))
            else:
                children.append(_leaf(o, f"kernels {ex(o.values[0])}"))
        return _block(item, f"trajectory {item.name.name} = demonstration {_string(item.path)}", children)
    if isinstance(item, n.Use):
        text = f"use {item.name.name} from {_string(item.path)}"
        if item.args:
            text += f" with ({_kwargs(item.args)})"
        return _leaf(item, text)
    if isinstance(item, n.Limits):
        children = []
        for e in item.entries:
            if isinstance(e, n.Limit):
                children.append(_leaf(e, f"{e.kind} {ex(e.value)}"))
            else:
                children.append(_leaf(e, f"workspace {_triple(e.low)} to {_triple(e.high)}"))
        return _block(item, "limits", children)
    if isinstance(item, n.Randomize):
        return _block(item, "randomize", [
            _leaf(e, f"{e.target.dotted} ~ {e.distribution}({', '.join(ex(a) for a in e.args)})")
            for e in item.entries])
    if isinstance(item, n.Defaults):
        return _block(item, "defaults", _prim_items(item.items, inner))
    if isinstance(item, n.Verify):
        words = {"runs": "runs", "success": "success >=", "duration": "duration <=", "peak_force": "peak_force <="}
        return _block(item, "verify", [_leaf(i, f"{words[i.kind]} {ex(i.value)}") for i in item.items])
    if isinstance(item, n.Primitive):
        head = ("adaptive " if item.adaptive else "") + f"primitive {item.name.name}"
        if item.description is not None:
            head += f" {_string(item.description)}"
        return _block(item, head, _prim_items(item.items, inner))
    if isinstance(item, n.CallState):
        return _block(item, f"call {item.name.name}", [
            _leaf(b, f"on {b.outcome} -> {_target(b.target)}") for b in item.branches])
    raise TypeError(type(item).__name__)


def _skill_unit(skill: n.Skill) -> Unit:
    head = f"skill {skill.name.name}" + (f" {_string(skill.description)}" if skill.description else "")
    return _block(skill, head, [_skill_item(i, INDENT) for i in skill.items])


class _Layout:
    def __init__(self, text: str, comments: tuple[n.Comment, ...]):
        self.src = source_lines(text)
        self.own: list[n.Comment] = []
        self.trailing: list[n.Comment] = []
        for c in comments:
            before = self.src[c.line - 1][: c.column - 1] if c.line <= len(self.src) else ""
            (self.trailing if before.strip() else self.own).append(c)
        self.out: list[str] = []
        self.placed: dict[int, tuple[int, int]] = {}  # out index -> source range

    def _commented(self, u: Unit) -> bool:
        """A comment lies within the lines of a unit written over several lines."""
        return u.start != u.end and any(u.start <= c.line <= u.end for c in self.own + self.trailing)

    def _blank_between(self, after: int, before: int) -> bool:
        return any(not self.src[k].strip() for k in range(after, min(before - 1, len(self.src))))

    def emit(self, units: list[Unit], indent: str, lo: int, hi: int) -> None:
        """Emit units and the own-line comments in (lo, hi) in source order.

        A comment inside a nested block is left to that block; one inside a
        multi-line statement goes just before the statement.
        """
        seq: list[tuple[int, int, object]] = [(u.start, 1, u) for u in units]
        for c in self.own:
            if not lo < c.line < hi:
                continue
            if any(u.children is not None and u.start <= c.line <= u.end for u in units):
                continue
            holder = next((u for u in units if u.start < c.line <= u.end), None)
            seq.append((holder.start if holder else c.line, 0, c))
        seq.sort(key=lambda t: (t[0], t[1], getattr(t[2], "line", 0)))
        prev_end = None
        for key, _, thing in seq:
            if prev_end is not None and key > prev_end and self._blank_between(prev_end, key):
                self.out.append("")
            if isinstance(thing, n.Comment):
                self.out.append(indent + thing.text.rstrip())
                prev_end = max(prev_end or 0, thing.line)
            else:
                self.unit(thing, indent)
                prev_end = thing.end

    def unit(self, u: Unit, indent: str) -> None:
        if u.fold is not None and not self._commented(u):
            u = Unit(u.start, u.end, [u.fold])
        for line in u.lines:
            self.out.append(indent + line if line else line)
            self.placed[len(self.out) - 1] = (u.start, u.start if u.children is not None else u.end)
        if u.children is not None:
            self.emit(u.children, indent + INDENT, u.start, u.end)
            self.out.append(indent + u.close)
            self.placed[len(self.out) - 1] = (u.end, u.end)

    def attach_trailing(self) -> None:
        """Put each trailing comment after the printed line of its source line, aligned (gofmt-style)
        with the comments of the neighbouring lines. Where one printed line collects several (a
        statement written over several lines, printed on one), they go above it, one per line."""
        notes: dict[int, list[str]] = {}
        for c in self.trailing:
            notes.setdefault(self._printed_line(c.line), []).append(c.text.rstrip())
        above = {i: texts for i, texts in notes.items() if len(texts) > 1}
        run: list[int] = []
        for index in sorted(set(notes) - set(above)) + [None]:
            if run and (index is None or index != run[-1] + 1):
                column = max(len(self.out[i]) for i in run) + 2
                for i in run:
                    self.out[i] = self.out[i].ljust(column) + notes[i][0]
                run = []
            if index is not None:
                run.append(index)
        for index in sorted(above, reverse=True):
            first = index
            while first > 0 and self.placed.get(first - 1) == self.placed[index]:
                first -= 1
            line = self.out[first]
            indent = line[: len(line) - len(line.lstrip())] + (INDENT if line.strip() == "}" else "")
            self.out[first:first] = [indent + text for text in above[index]]  # above a `}`: inside its block

    def _printed_line(self, line: int) -> int:
        """The printed line that a trailing comment on source line `line` goes with: the one ending
        there, else one standing for it, else the last of the statement begun before it (a
        continuation the statement's own lines do not cover)."""
        ending = [i for i, (_, end) in self.placed.items() if end == line]
        covering = [i for i, (start, end) in self.placed.items() if start <= line <= end]
        if ending or covering:
            return max(ending or covering)
        earlier = [i for i, (start, _) in self.placed.items() if start <= line]
        return max(earlier, key=lambda i: (self.placed[i][0], i), default=0)


def reformat(text: str, path: str = "<input>") -> tuple[Optional[str], list]:
    """The canonical text of a file in its own line endings (the most common of LF, CRLF and old Mac
    CRs, throughout; a stray one does not convert the file), or None when it does not parse; and the
    parser's diagnostics. A byte-order mark that starts the text starts the canonical one too."""
    from amp_dsl.lang.parser import parse

    mark = "\ufeff" if text.startswith("\ufeff") else ""
    text = text[len(mark):]
    crlf = text.count("\r\n")
    counts = {"\n": text.count("\n") - crlf, "\r\n": crlf, "\r": text.count("\r") - crlf}
    ending = max(counts, key=counts.get)
    plain = text.replace("\r\n", "\n").replace("\r", "\n")
    source, diagnostics = parse(plain, path, comments=True)
    if source is None:
        return None, diagnostics
    formatted = format_source(source, plain)
    return mark + formatted.replace("\n", ending), diagnostics


def format_source(source: n.SourceFile, text: str) -> str:
    """The canonical text of a parsed file; formatting twice gives the same text."""
    layout = _Layout(text, source.comments)
    skill = _skill_unit(source.skill)
    layout.emit([skill], "", 0, 10 ** 9)
    layout.attach_trailing()
    return "\n".join(layout.out).rstrip() + "\n"
