"""Renders diagnostics: compiler-style text with the source line and a caret, or JSON."""

from __future__ import annotations

import json
import unicodedata
from typing import Iterable, Optional

from amp_dsl.lang.diagnostics import Diagnostic
from amp_dsl.lang.lexer import source_lines


def _excerpt(diagnostic: Diagnostic, text: Optional[str]) -> list[str]:
    if text is None:
        return []
    lines = source_lines(text)
    line_no = diagnostic.span.line
    if not 1 <= line_no <= len(lines):
        return []
    line = lines[line_no - 1].expandtabs(1)
    start = max(diagnostic.span.column, 1)
    end = diagnostic.span.end_column if diagnostic.span.end_line == line_no else len(line) + 1
    span = line[start - 1:min(end, len(line) + 1) - 1]
    gutter = f"{line_no:>4} | "
    return [gutter + line, " " * (len(gutter) + _columns(line[:start - 1])) + "^" + "~" * (max(1, _columns(span)) - 1)]


def _columns(text: str) -> int:
    """Terminal columns of `text`: two for a wide (CJK) character, none for a combining mark."""
    return sum(0 if unicodedata.combining(c) else 2 if unicodedata.east_asian_width(c) in "WF" else 1 for c in text)


def format_text(diagnostics: Iterable[Diagnostic], texts: dict[str, Optional[str]]) -> str:
    """`file:line:col: severity CODE: message`, then the line and a caret under the span."""
    out = []
    for d in diagnostics:
        out.append(f"{d.file}:{d.span.line}:{d.span.column}: {d.severity} {d.code}: {d.message}")
        out.extend(_excerpt(d, texts.get(d.file)))
    return "\n".join(out)


def format_json(diagnostics: Iterable[Diagnostic]) -> str:
    return json.dumps([d.as_json() for d in diagnostics], indent=2, ensure_ascii=False)


def summary(diagnostics: list[Diagnostic], files: int) -> str:
    errors = sum(d.is_error for d in diagnostics)
    warnings = len(diagnostics) - errors
    plural = lambda k, word: f"{k} {word}{'' if k == 1 else 's'}"  # noqa: E731
    return f"{plural(files, 'file')} checked: {plural(errors, 'error')}, {plural(warnings, 'warning')}"
