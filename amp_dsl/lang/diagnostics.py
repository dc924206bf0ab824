"""The registry of diagnostic codes and the plain-data diagnostic record."""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Iterable, Literal, Optional

from amp_dsl.lang.nodes import Span

Severity = Literal["error", "warning"]


@dataclass(frozen=True)
class Code:
    code: str
    severity: Severity
    title: str


_CODES = [
    ("E001", "error", "syntax error"),
    ("E002", "error", "file missing or unreadable"),
    ("E010", "error", "duplicate name"),
    ("E011", "error", "unknown name"),
    ("E012", "error", "start missing or not a primitive/call"),
    ("E020", "error", "axis set twice"),
    ("E021", "error", "axis not set"),
    ("E022", "error", "set-point dimension does not fit the axis"),
    ("E023", "error", "bad range"),
    ("E024", "error", "learned set-point outside an adaptive primitive"),
    ("E025", "error", "adaptive primitive without learned axis or learn block"),
    ("E026", "error", "position set-point in a moving tcp frame"),
    ("E027", "error", "set-point reads a signal other than time"),
    ("E028", "error", "residual that cannot act on its base"),
    ("E030", "error", "dimension mismatch"),
    ("E031", "error", "wrong type"),
    ("E032", "error", "unknown function or wrong arguments"),
    ("E040", "error", "unknown algorithm"),
    ("E041", "error", "unknown or invalid hyperparameter or learn setting"),
    ("E042", "error", "no reward"),
    ("E043", "error", "empty or non-numeric observation"),
    ("E050", "error", "set-point or range beyond a limit"),
    ("E060", "error", "unknown world, world parameter, object or site"),
    ("E061", "error", "unknown randomize target"),
    ("E070", "error", "trajectory file missing or malformed"),
    ("E080", "error", "use cycle"),
    ("W100", "warning", "primitive unreachable from start"),
    ("W101", "warning", "primitive without any stop condition"),
    ("W102", "warning", "primitive without a time bound"),
    ("W103", "warning", "no path from start to success"),
    ("W104", "warning", "condition can never fire"),
    ("W105", "warning", "unused declaration"),
    ("W106", "warning", "privileged truth frame used outside reward/success"),
    ("W107", "warning", "adaptive primitive without a success predicate"),
    ("W108", "warning", "skill without a `limits` block"),
    ("W109", "warning", "`speed` has no effect on a velocity axis"),
]

CODES: dict[str, Code] = {c: Code(c, s, t) for c, s, t in _CODES}  # type: ignore[arg-type]


@dataclass(frozen=True)
class Diagnostic:
    """One finding: plain data, rendered elsewhere."""

    file: str
    span: Span
    code: str
    message: str

    @property
    def severity(self) -> Severity:
        return CODES[self.code].severity

    @property
    def is_error(self) -> bool:
        return self.severity == "error"

    def sort_key(self) -> tuple:
        return (self.file, self.span.line, self.span.column, self.code, self.message)

    def as_json(self) -> dict:
        return {
            "file": self.file,
            "line": self.span.line,
            "column": self.span.column,
            "end_line": self.span.end_line,
            "end_column": self.span.end_column,
            "severity": self.severity,
            "code": self.code,
            "message": self.message,
        }


class Reporter:
    """Collects diagnostics for one file; rules call `report` and carry on."""

    def __init__(self, file: str):
        self.file = file
        self.diagnostics: list[Diagnostic] = []
        #: id of a finding -> (the finding, kept so that its id is not reused; where the values it is about
        #: are written, when that is not just its own span)
        self.about: dict[int, tuple[Diagnostic, tuple[Span, ...]]] = {}

    def report(self, code: str, span: Span, message: str, file: Optional[str] = None,
               about: Optional[tuple[Span, ...]] = None) -> None:
        assert code in CODES, code
        self.diagnostics.append(Diagnostic(file or self.file, span, code, message))
        if about is not None:
            self.about[id(self.diagnostics[-1])] = (self.diagnostics[-1], about)

    def spans_about(self, d: Diagnostic) -> tuple[Span, ...]:
        """Where the values a finding is about are written: as its report said (nothing, for a finding about
        a whole declaration), or else its own span."""
        return self.about[id(d)][1] if id(d) in self.about else (d.span,)

    def extend(self, diagnostics: Iterable[Diagnostic]) -> None:
        """Add findings not yet here (a used file's, met again through another `use`, are the same)."""
        known = set(self.diagnostics)
        self.diagnostics.extend(d for d in dict.fromkeys(diagnostics) if d not in known)

    @property
    def has_errors(self) -> bool:
        return any(d.is_error for d in self.diagnostics)


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """A ' (did you mean `x`?)' suffix, or '' when nothing is close."""
    close = difflib.get_close_matches(name, sorted(set(candidates)), n=1, cutoff=0.6)
    return f"; did you mean `{close[0]}`?" if close else ""


def one_of(words: Iterable[str], quote: bool = True) -> str:
    items = sorted(set(words))
    shown = [f"`{w}`" if quote else w for w in items]
    if len(shown) <= 1:
        return "".join(shown)
    return ", ".join(shown[:-1]) + " or " + shown[-1]


def unique_sorted(diagnostics: Iterable[Diagnostic]) -> list[Diagnostic]:
    """Diagnostics in source order, each reported once."""
    return sorted(set(diagnostics), key=Diagnostic.sort_key)
