"""The front end's stages chained for one file: read, parse, check (each gated on the previous)."""

from __future__ import annotations

import contextlib
import gc
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from amp_dsl.lang import model as m
from amp_dsl.lang import nodes as n
from amp_dsl.lang.checker import Override, UsageError, check
from amp_dsl.lang.checker.expressions import Context, ExpressionChecker, Scope
from amp_dsl.lang.diagnostics import Diagnostic, Reporter, unique_sorted
from amp_dsl.lang.parser import parse, parse_expression

_WHOLE_FILE = n.Span(line=1, column=1, end_line=1, end_column=1)


class InputError(Exception):
    """A file named on the command line that does not exist or is not a file (exit 2)."""


@dataclass
class Checked:
    path: str
    text: Optional[str]
    source: Optional[n.SourceFile]
    model: Optional[m.Skill]
    diagnostics: list[Diagnostic] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.model is not None


def read_source(path: Path, display: str) -> tuple[Optional[str], list[Diagnostic]]:
    """The file's text, or E002 when it cannot be read or is not UTF-8."""
    try:
        data = path.read_bytes()
    except OSError as error:
        return None, [Diagnostic(display, _WHOLE_FILE, "E002", f"cannot read `{display}`: {error.strerror}")]
    try:
        return data.decode("utf-8"), []
    except UnicodeDecodeError as error:
        line = data[: error.start].count(b"\n") + 1
        column = error.start - (data.rfind(b"\n", 0, error.start) + 1) + 1
        span = n.Span(line=line, column=column, end_line=line, end_column=column + 1)
        return None, [Diagnostic(display, span, "E002", f"`{display}` is not UTF-8 text "
                                 f"(byte 0x{data[error.start]:02x} at line {line}, column {column})")]


@contextlib.contextmanager
def _fewer_collections():
    """Parsing and checking allocate many small acyclic objects; like mypy, collect less often meanwhile."""
    old = gc.get_threshold()
    gc.set_threshold(200_000, 30, 30)
    try:
        yield
    finally:
        gc.set_threshold(*old)


def check_text(text: str, path: str = "<string>", overrides: Optional[dict[str, Override]] = None) -> Checked:
    with _fewer_collections():
        source, diagnostics = parse(text, path)
        if source is None:
            return Checked(path, text, None, None, diagnostics)
        model, diagnostics = check(source, path, overrides, _load_used, (_resolved(path),))
    return Checked(path, text, source, model, unique_sorted(diagnostics))


def _resolved(path: str) -> Path:
    return Path(path).resolve()


def _load_used(path: Path, overrides: dict[str, Override], stack: tuple[Path, ...]):
    """Loader for `use`: parse and check a sub-skill in the caller's context."""
    display = str(path)
    text, diagnostics = read_source(path, display)
    if text is None:
        return None, diagnostics
    source, diagnostics = parse(text, display)
    if source is None:
        return None, diagnostics
    return check(source, display, overrides, _load_used, stack + (path,))


def check_file(path: Path, overrides: Optional[dict[str, str]] = None) -> Checked:
    """Read, parse and check one skill file. Raises InputError / UsageError for command-line mistakes."""
    display = str(path)
    if not path.exists():
        raise InputError(f"{display}: no such file")
    if path.is_dir():
        raise InputError(f"{display}: is a directory, not a skill file")
    text, diagnostics = read_source(path, display)
    if text is None:
        return Checked(display, None, None, None, diagnostics)
    return check_text(text, display, parse_overrides(overrides or {}))


def parse_overrides(raw: dict[str, str]) -> dict[str, Override]:
    """`--set NAME=VALUE` values as quantities; a value that is not one is a UsageError."""
    out = {}
    for name, text in raw.items():
        node = parse_expression(text)
        if node is None:
            raise UsageError(f"--set {name}={text}: `{text}` is not a quantity (write e.g. `5mm/s` or `2 N`)")
        reporter = Reporter("<--set>")
        info = ExpressionChecker(reporter, Scope()).check(node, Context())
        if reporter.diagnostics or info.const is None or isinstance(info.const, bool):
            raise UsageError(f"--set {name}={text}: `{text}` is not a constant quantity")
        out[name] = Override(float(info.const), info.dim, text)
    return out


def skill_files(paths: list[Path]) -> list[Path]:
    """Expand directories into the `.mpnet` files below them (sorted); files stay as given."""
    out: list[Path] = []
    for path in paths:
        if path.is_dir():
            out.extend(sorted(path.rglob("*.mpnet")))
        else:
            out.append(path)
    return out


__all__ = ["Checked", "InputError", "UsageError", "check_file", "check_text", "read_source", "skill_files"]
