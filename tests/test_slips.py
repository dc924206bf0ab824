"""The common slips get a message about the slip, on the line to edit (fixtures in tests/slips/).

Each fixture's first line is `# slip: LINE: TEXT`: the one diagnostic must stand on LINE and contain TEXT.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from amp_dsl.lang.checker.learning import DEFAULT_HORIZON
from amp_dsl.pipeline import check_file, check_text

FIXTURES = sorted((Path(__file__).parent / "slips").glob("*.mpnet"))
SKILL = (Path(__file__).parents[1] / "skills" / "han_modular_plus.mpnet").read_text()


@pytest.mark.parametrize("path", FIXTURES, ids=[p.stem for p in FIXTURES])
def test_a_slip_is_named_where_it_is(path: Path):
    line, text = re.match(r"# slip: (\d+): (.*)", path.read_text().splitlines()[0]).groups()
    diagnostics = check_file(path).diagnostics
    assert len(diagnostics) == 1, diagnostics
    assert diagnostics[0].span.line == int(line) and text in diagnostics[0].message, diagnostics[0]


def _edited(line_text: str, new: str) -> str:
    assert SKILL.count(line_text) == 1
    return SKILL.replace(line_text, new)


def test_a_missing_brace_in_a_long_net_names_the_primitive_left_open():
    text = _edited('        timeout 4 s -> failure "no contact"\n    }\n', '        timeout 4 s -> failure "no contact"\n')
    (d,) = check_text(text).diagnostics
    opened = text.splitlines().index('    primitive approach "move down until contact" {') + 1
    assert d.code == "E001" and d.span.line == opened
    assert d.message.startswith(f"missing `}}`: `primitive approach {{` opened on line {opened}")


def test_a_missing_brace_of_an_inner_block_names_that_block():
    text = _edited("                net = [64, 64]\n            }\n", "                net = [64, 64]\n")
    (d,) = check_text(text).diagnostics
    assert d.span.line == text.splitlines().index("            hyper {") + 1 and "`hyper {`" in d.message


def test_braces_that_balance_leave_the_parser_message():
    (d,) = check_text(_edited("        z: force contact\n", "        z: force contact contact\n")).diagnostics
    assert d.code == "E001" and d.message.startswith("unexpected `")


def test_a_param_read_both_ways_is_reported_at_the_wrong_reads():
    """A length read as a length somewhere is declared right: the reads as a force are the mistakes."""
    text = _edited("    param contact = 2 N\n", "    param contact = 2 mm\n")
    text = text.replace("until depth < 14.6 mm -> insert", "until depth < contact -> insert")
    lines = {d.span.line for d in check_text(text).diagnostics}
    declared = text.splitlines().index("    param contact = 2 mm") + 1
    assert declared not in lines and len(lines) == 2


def test_a_correct_skill_is_untouched():
    assert check_text(SKILL).diagnostics == []


def test_a_byte_order_mark_is_not_a_syntax_error(tmp_path):
    path = tmp_path / "bom.mpnet"
    path.write_bytes(b"\xef\xbb\xbf" + SKILL.encode())
    assert check_file(path).diagnostics == []


def test_a_brace_after_words_that_open_no_block_is_named_the_block():
    (d,) = check_text("skill s {\n    world surface\n    y s K rQ {\n").diagnostics
    assert d.code == "E001" and "y s K" not in d.message


@pytest.mark.parametrize("text", [
    "skill s {\n    world surface param\n    param $ = 1 mm\n}\n", "skill s {\n  param\n  param $ = 1 mm\n}\n",
    "skill s {\n  param p\n  $ = 1\n}\n", "skill s", "#", "# c\r\n# d", "skill s {\n    param x =\n",
])
def test_a_syntax_error_spans_text_of_its_line_and_quotes_only_what_is_written(text: str):
    """An end at or after its start, within the line (one past its end at most); a declaration named
    as written, on one line."""
    (d,) = check_text(text).diagnostics
    lines = text.replace("\r\n", "\n").split("\n")
    assert d.code == "E001" and (d.span.line, d.span.column) <= (d.span.end_line, d.span.end_column)
    assert d.span.end_line <= len(lines) and d.span.end_column <= len(lines[d.span.end_line - 1]) + 1, d
    assert "param param" not in d.message and "`param p =`" not in d.message


def test_a_timeout_too_long_to_count_in_decisions_leaves_the_default_horizon():
    text = ("skill s {\n    world surface\n    start p\n    adaptive primitive p {\n"
            "        x, y, z: velocity in [-5, 5] mm/s\n        a, b, c: velocity 0 deg/s\n"
            "        timeout 1e308 s -> success\n        learn {\n            observe force.x\n"
            "            reward 0\n            success time > 1 s\n        }\n    }\n"
            "    limits { force 30 N  velocity 50 mm/s  time 20 s }\n}\n")
    checked = check_text(text)
    assert checked.ok and checked.model.states["p"].learn.horizon == DEFAULT_HORIZON
