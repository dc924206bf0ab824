"""Syntax errors explained by the slip that caused them, not by what the parser expected next.

An LALR parser notices a missing `}` only where the text stops making sense,
often a whole primitive later. When a file does not parse, these checks look
at the whole text for the common slips and name the place a person has to
edit: the block left open (found by indentation, as rustc does), the `}` that
closes nothing, the `->` with no target after it, a unit the language does
not spell (`5 kN`, whose `kN` may only stop the parser a line later).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Optional

from amp_dsl.lang import nodes as n
from amp_dsl.lang.diagnostics import Diagnostic
from amp_dsl.lang.lexer import scan, source_lines
from amp_dsl.lang.units import UNITS, unit_meant


#: the words that open a block: a `{` after anything else is named "the block"
_BLOCKS = {"skill", "primitive", "adaptive", "call", "limits", "randomize", "defaults", "verify", "learn", "hyper",
           "trajectory"}


@dataclass(frozen=True)
class _Brace:
    line: int
    column: int
    indent: int          # indentation of the brace's line
    leads_line: bool     # only blanks and other `}` before it on its line
    opens: str = ""      # for `{`: the words before it on its line (`primitive approach`)

    @property
    def span(self) -> n.Span:
        return n.Span(self.line, self.column, self.line, self.column + 1)


def _braces(text: str) -> list[tuple[str, _Brace]]:
    lines = source_lines(text)
    out, words, word_line = [], [], 0
    for kind, value, line, column in scan(text):
        if line != word_line:
            words, word_line = [], line
        if kind == "word":
            words.append(value)
        if value in ("{", "}"):
            source = lines[line - 1] if line <= len(lines) else ""
            indent = len(source) - len(source.lstrip(" \t"))
            leads = not source[:column - 1].replace("}", "").strip()
            out.append((value, _Brace(line, column, indent, leads, " ".join(words))))
            words = []
    return out


def _unbalanced(text: str, path: str) -> Optional[Diagnostic]:
    """A missing or an extra `}`: the block that was never closed, or the brace that closes nothing.

    A `}` that leads its line and sits left of the line that opened the block it would close shows
    that block was left open; one that sits right of it does not belong there. Without such a hint, the innermost block
    open at the end of the file (or the first `}` with nothing open) is named."""
    braces = _braces(text)
    opened = sum(1 for kind, _ in braces if kind == "{")
    closed = len(braces) - opened
    if opened == closed:
        return None
    stack: list[_Brace] = []
    left_open: list[_Brace] = []
    stray: list[_Brace] = []
    for kind, brace in braces:
        if kind == "{":
            stack.append(brace)
            continue
        if not stack:
            stray.append(brace)
            continue
        if brace.leads_line and stack[-1].line < brace.line:
            while len(stack) > 1 and brace.indent < stack[-1].indent:
                left_open.append(stack.pop())
            if brace.indent > stack[-1].indent and closed > opened:
                stray.append(brace)
                continue
        stack.pop()
    if opened > closed:
        block = left_open[0] if left_open else _closed_by_repair(text, braces) or stack[-1]
        what = f"`{block.opens} {{`" if block.opens.split(" ")[0] in _BLOCKS else "the block"
        return Diagnostic(path, block.span, "E001", f"missing `}}`: {what} opened on line {block.line} is never "
                          "closed; add a `}` where it should end")
    brace = stray[0] if stray else braces[-1][1]
    return Diagnostic(path, brace.span, "E001", f"unmatched `}}`: one `}}` too many on line {brace.line}; remove it "
                      "or add the `{` it was meant to close")


#: a file this long is not repaired by trial (each trial is a parse)
_REPAIR_LINES = 2000


def _closed_by_repair(text: str, braces: list[tuple[str, _Brace]]) -> Optional[_Brace]:
    """In a file without indentation: the block that, closed by one `}` inserted before a line that starts
    with `}` or opens a block, makes the whole file parse (the first such line), or None. (An indented file
    has its indentation to go by, and a half-typed block in it costs no parses.)"""
    from amp_dsl.lang.parser import _lark

    lines = source_lines(text, keepends=True)
    if len(lines) > _REPAIR_LINES or any(brace.indent for _, brace in braces):  # indented: its hint is enough
        return None
    starts = {brace.line for kind, brace in braces if brace.leads_line or kind == "{"}
    for line in sorted(starts):
        repaired = "".join(lines[:line - 1]) + "}\n" + "".join(lines[line - 1:])
        try:
            _lark().parse(repaired)
        except Exception:  # lark's errors, and the parser's own refusals (a number too large): not this slip
            continue
        stack = []
        for kind, brace in braces:
            if brace.line >= line:
                break
            if kind == "{":
                stack.append(brace)
            elif stack:
                stack.pop()
        return stack[-1] if stack else None
    return None


def _code(text: str) -> list[tuple[str, str, int, int]]:
    """The lexemes of `text` but its comments, and an end after the last."""
    lexemes = [lexeme for lexeme in scan(text) if lexeme[0] != "comment"]
    last = lexemes[-1][2] if lexemes else 1
    return lexemes + [("end", "", last + 1, 1), ("end", "", last + 1, 1)]


def _stopped_by(lexemes, i: int, stopped: int) -> bool:
    """Whether a slip whose last lexeme is lexemes[i] explains a parser that stopped on line `stopped`: on
    the line of one of the two lexemes after it, the next line's first word taken for what is missing.
    A value or target written on the next line is the language's too; a parser stopped further on is
    another mistake."""
    return stopped in (lexemes[i + 1][2], lexemes[i + 2][2])


def _arrow_without_target(text: str, path: str, stopped: int) -> Optional[Diagnostic]:
    """The `->` with nothing after it on its line where the parser stopped just after (it took the next
    line's first word as its target)."""
    lexemes = _code(text)
    for i, (kind, value, line, column) in enumerate(lexemes[:-2]):
        after = lexemes[i + 1]
        if value == "->" and (after[2] != line or after[0] != "word") and _stopped_by(lexemes, i, stopped):
            return Diagnostic(path, n.Span(line, column, line, column + 2), "E001",
                              "`->` without a target: name the next primitive, `success` or `failure "
                              "\"reason\"` after it, on the same line")
    return None


#: the words a line of a skill, a primitive or a block starts with: a close misspelling of one at the start of
#: the line where the parser stopped is the likely slip
_LINE_STARTS = ("skill", "world", "param", "signal", "frame", "trajectory", "use", "limits", "randomize", "defaults",
                "verify", "start", "primitive", "adaptive", "call", "until", "timeout", "stiffness", "speed", "tool",
                "learn", "algorithm", "observe", "reward", "rate", "horizon", "episodes", "success", "noise",
                "curriculum", "hyper", "policy", "force", "torque", "velocity", "time", "workspace", "runs",
                "duration", "peak_force")


def _misspelt_keyword(text: str, path: str, line: int) -> Optional[Diagnostic]:
    """A misspelt keyword opening the line where the parser stopped (`untill`, `timout`, `primitve`)."""
    import difflib

    for kind, value, at_line, column in scan(text):
        if at_line == line:
            if kind != "word" or value in _LINE_STARTS:
                return None
            close = difflib.get_close_matches(value, _LINE_STARTS, n=1, cutoff=0.8)
            if not close:
                return None
            return Diagnostic(path, n.Span(line, column, line, column + len(value)), "E001",
                              f"`{value}` does not start a line here; did you mean `{close[0]}`?")
    return None


def _declaration_without_value(text: str, path: str, stopped: int) -> Optional[Diagnostic]:
    """The `param NAME =` (or `signal`, `frame`), written on one line with nothing after the `=`, where the
    parser stopped just after."""
    lexemes = _code(text)
    for i, (kind, value, line, column) in enumerate(lexemes[:-4]):
        name, equals = lexemes[i + 1], lexemes[i + 2]
        if (value in ("param", "signal", "frame") and name[0] == "word" and name[1] not in _LINE_STARTS
                and equals[1] == "=" and name[2] == equals[2] == line and lexemes[i + 3][2] != line
                and _stopped_by(lexemes, i + 2, stopped)):
            return Diagnostic(path, n.Span(line, column, line, equals[3] + 1), "E001",
                              f"`{value} {name[1]} =` has no value: write it after the `=`, on the same line")
    return None


def explain(text: str, path: str, line: int) -> Optional[Diagnostic]:
    """The slip behind a syntax error in `text` that the parser noticed on `line`, if it is a common one."""
    return (_unbalanced(text, path) or _arrow_without_target(text, path, line)
            or _declaration_without_value(text, path, line) or _misspelt_keyword(text, path, line))


_NUMBER_THEN_WORD = re.compile(r"\d\s*([A-Za-z]+)$")
_PER_WORD = re.compile(r"/([A-Za-z]+)")
_NUMBER_WORD = re.compile(r"\d\s*([A-Za-z]+(?:/[A-Za-z]+)?)(?![\w.(])")


def unit_slip(text: str, line: int, column: int, token: str, shown: str) -> tuple[str, Optional[n.Span]]:
    """A hint where the parser stops at `token` (`shown` as the message names it) on a unit the language
    does not spell: at the word after a number (`5 kN`) or at the `/` of one (`5 Mm/s`), as text to add to
    the message; or further on, where that word read as the start of the next statement (`z: force 5 kN`
    before an `until` line), as the whole message with the word's span, where the defect is."""
    lines = source_lines(text)
    here = _unit_slip_at(lines[line - 1], column, token)
    if here:
        return here, None
    for number in (line, line - 1):  # the line stopped at, before the token, and the one above it
        if number < 1:
            continue
        source = lines[number - 1][:column - 1] if number == line else lines[number - 1]
        for match in reversed(list(_NUMBER_WORD.finditer(source.split("#")[0]))):
            meant = unit_meant(match.group(1))
            if meant:
                span = n.Span(number, match.start(1) + 1, number, match.end(1) + 1)
                return (f"`{match.group(1)}` is not a unit of the language: if it is the unit of the number "
                        f"before it, {meant} (read as the start of a statement, it stopped the parser at "
                        f"{shown} on line {line})"), span
        for match in reversed(list(_NAME_UNIT.finditer(source.split("#")[0]))):
            name, unit = match.groups()
            if unit in UNITS:
                span = n.Span(number, match.start(2) + 1, number, match.end(2) + 1)
                return (f"`{unit}` after `{name}`: a name's value carries its unit, so write `{name}` alone (read "
                        f"as the start of a statement, `{unit}` stopped the parser at {shown} on line {line})"), span
    return "", None


#: a name and a unit after it (`z: force press N`)
_NAME_UNIT = re.compile(r"(?<![\w.])([A-Za-z_]\w*)(?=\s+([A-Za-z]+(?:/[A-Za-z]+)?)(?![\w.(]))")


def _unit_slip_at(source: str, column: int, token: str) -> str:
    before, after = source[:column - 1], source[column - 1:]
    if token == "/":
        number_then_word, rest = _NUMBER_THEN_WORD.search(before), after
    elif re.fullmatch(r"[A-Za-z]+", token) and re.search(r"\d\s+$", before):
        number_then_word, rest = re.match(r"[A-Za-z]+", after), after[len(token):]
    else:
        return ""
    if number_then_word is None:
        return ""
    word = number_then_word.group(1) if token == "/" else number_then_word.group(0)
    per = _PER_WORD.match(rest)
    if per:
        word += per.group(0)
    meant = unit_meant(word)
    return f"; if `{word}` is the unit of the number before it, {meant}" if meant else ""
