"""`amp-run`: thin commands over the pipeline; exit 0 ok, 1 the skill is wrong, 2 usage or I/O problem."""

from __future__ import annotations

import os
import sys
from enum import Enum
from pathlib import Path
from typing import List, Optional

import typer

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Manipulation Primitive Nets: check, format, graph and run .mpnet skills.",
)

EXIT_OK, EXIT_SKILL, EXIT_USAGE = 0, 1, 2


class Fail(Exception):
    """A user mistake: one line on stderr and exit code 2."""


def _sets(values: Optional[List[str]]) -> dict[str, str]:
    out = {}
    for item in values or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise Fail(f"--set {item}: write NAME=VALUE, e.g. --set approach_speed=5mm/s")
        out[name.strip()] = value.strip()
    return out


SetOption = typer.Option(None, "--set", help="Override a param: NAME=VALUE (repeatable).", metavar="NAME=VALUE")


class CheckFormat(str, Enum):
    text = "text"
    json = "json"


class GraphFormat(str, Enum):
    json = "json"
    dot = "dot"
    mermaid = "mermaid"
    png = "png"


def _checked(paths: List[Path], sets: dict[str, str]):
    from amp_dsl.pipeline import InputError, UsageError, check_file, skill_files

    files = skill_files(paths)
    if not files:
        raise Fail("no .mpnet files found in " + ", ".join(map(str, paths)))
    try:
        return [check_file(p, sets) for p in files]
    except (InputError, UsageError) as error:
        raise Fail(str(error))


def _texts(results) -> dict:
    texts = {r.path: r.text for r in results}
    for r in results:
        for d in r.diagnostics:
            if d.file not in texts:
                try:
                    texts[d.file] = Path(d.file).read_text(encoding="utf-8")
                except (OSError, UnicodeDecodeError):
                    texts[d.file] = None
    return texts


@app.command()
def check(
    files: List[Path] = typer.Argument(..., help="Skill files or folders of them."),
    format: CheckFormat = typer.Option(CheckFormat.text, "--format", help="text or json."),
    strict: bool = typer.Option(False, "--strict", help="Warnings fail too."),
    set_: Optional[List[str]] = SetOption,
) -> int:
    """Parse and check skills; print diagnostics."""
    from amp_dsl.lang import report

    results = _checked(files, _sets(set_))
    diagnostics = [d for r in results for d in r.diagnostics]
    if format == CheckFormat.json:
        typer.echo(report.format_json(diagnostics))
    else:
        if diagnostics:
            typer.echo(report.format_text(diagnostics, _texts(results)))
        typer.echo(report.summary(diagnostics, len(results)), err=True)
    failed = any(d.is_error for d in diagnostics) or (strict and diagnostics)
    return EXIT_SKILL if failed else EXIT_OK


@app.command()
def fmt(
    files: List[Path] = typer.Argument(..., help="Skill files or folders of them."),
    check_only: bool = typer.Option(False, "--check", help="Change nothing; exit 1 if a file would change."),
) -> int:
    """Rewrite skills in canonical layout (comments kept)."""
    from amp_dsl.lang import report
    from amp_dsl.lang.formatter import format_source
    from amp_dsl.lang.parser import parse
    from amp_dsl.pipeline import read_source, skill_files

    status = EXIT_OK
    for path in skill_files(files):
        if not path.is_file():
            raise Fail(f"{path}: no such file")
        text, diagnostics = read_source(path, str(path))
        source = None
        if text is not None:
            source, diagnostics = parse(text, str(path), comments=True)
        if source is None:
            typer.echo(report.format_text(diagnostics, {str(path): text}))
            status = EXIT_SKILL
            continue
        formatted = format_source(source, text)
        if formatted == text:
            continue
        if check_only:
            typer.echo(f"would reformat {path}")
            status = EXIT_SKILL
        else:
            path.write_text(formatted, encoding="utf-8")
            typer.echo(f"reformatted {path}", err=True)
    return status


@app.command()
def graph(
    file: Path = typer.Argument(..., help="A skill file."),
    format: GraphFormat = typer.Option(GraphFormat.json, "--format", help="json, dot, mermaid or png."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write here instead of stdout (png: default SKILL.png)."),
    set_: Optional[List[str]] = SetOption,
) -> int:
    """The checked net as a graph."""
    from amp_dsl.lang import report

    (result,) = _checked([file], _sets(set_))
    if not result.ok:
        typer.echo(report.format_text(result.diagnostics, _texts([result])), err=True)
        return EXIT_SKILL
    from amp_dsl.graph import build, render

    g = build.build_graph(result.model)
    if format == GraphFormat.png:
        target = out or Path(f"{file.stem}.png")
        render.to_png(g, target)
        typer.echo(f"wrote {target}", err=True)
        return EXIT_OK
    text = {GraphFormat.json: build.to_json, GraphFormat.dot: render.to_dot,
            GraphFormat.mermaid: render.to_mermaid}[format](g)
    if out is None:
        typer.echo(text, nl=False)
    else:
        try:
            out.write_text(text, encoding="utf-8")
        except OSError as error:
            raise Fail(f"{out}: cannot write: {error.strerror}")
        typer.echo(f"wrote {out}", err=True)
    return EXIT_OK


def run(argv: Optional[List[str]] = None) -> int:
    """Run `amp-run` with `argv`; every user mistake becomes one line on stderr and exit code 2."""
    os.environ.setdefault("PYDANTIC_DISABLE_PLUGINS", "__all__")  # no plugins used; saves the entry-point scan
    try:
        code = app(args=argv, prog_name="amp-run", standalone_mode=False)
    except Fail as error:
        typer.echo(f"amp-run: error: {error}", err=True)
        code = EXIT_USAGE
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("amp-run: interrupted", err=True)
        code = 130
    except Exception as error:
        # typer's (vendored click) usage errors: bad option, bad value, missing argument
        if getattr(error, "exit_code", None) != EXIT_USAGE or not hasattr(error, "format_message"):
            raise
        typer.echo(f"amp-run: error: {error.format_message()}", err=True)
        code = EXIT_USAGE
    return code if isinstance(code, int) else EXIT_OK


def main() -> None:
    """Console entry point. Like mypy, it exits without tearing down the heap of a large
    checked skill (which costs as much as a third of checking it)."""
    code = run()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    main()
