"""One fixture per diagnostic code: the expected codes are written on the offending lines."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import PRESS_SKILL

from amp_dsl.lang.diagnostics import CODES
from amp_dsl.pipeline import check_file, check_text

FIXTURES = Path(__file__).parent / "diagnostics"
EXPECT = re.compile(r"#\s*expect:\s*([A-Z0-9, ]+)")


def expected(path: Path) -> set[tuple[int, str]]:
    text = path.read_bytes().decode("latin-1")
    out = set()
    for number, line in enumerate(text.splitlines(), start=1):
        match = EXPECT.search(line)
        if match:
            out |= {(number, code.strip()) for code in match.group(1).split(",") if code.strip()}
    return out


FILES = sorted(FIXTURES.glob("*.mpnet"))


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_fixture_reports_exactly_its_codes(path: Path):
    result = check_file(path)
    got = {(d.span.line, d.code) for d in result.diagnostics}
    assert got == expected(path), "\n".join(f"{d.span.line}: {d.code} {d.message}" for d in result.diagnostics)


def test_every_code_has_a_fixture():
    covered = {code for path in FILES for _, code in expected(path)}
    assert covered == set(CODES)


def test_every_code_is_documented():
    documented = set(re.findall(r"^### ([EW]\d{3})", (FIXTURES.parents[1] / "docs" / "diagnostics.md").read_text(),
                                re.MULTILINE))
    assert documented == set(CODES)


def test_several_defects_are_reported_in_one_run():
    result = check_file(FIXTURES / "many_defects.mpnet")
    assert len({d.span.line for d in result.diagnostics}) == 6
    assert result.model is None


def test_diagnostics_are_precise_and_explained():
    result = check_file(FIXTURES / "E011_unknown_name.mpnet")
    first = result.diagnostics[0]
    assert first.code == "E011" and "did you mean `force.z`" in first.message
    assert (first.span.line, first.span.column, first.span.end_column) == (8, 15, 22)


def test_unit_hint_names_the_expected_dimension():
    result = check_file(FIXTURES / "E030_dimension_mismatch.mpnet")
    messages = {d.span.line: d.message for d in result.diagnostics}
    assert "a force" in messages[5] and "a time" in messages[13]
    assert "write e.g. `2 N`" in messages[11]


def test_unknown_hyperparameter_lists_the_allowed_ones():
    (diagnostic,) = check_file(FIXTURES / "E041_unknown_hyperparameter.mpnet").diagnostics
    assert "`SAC` has no hyperparameter `clip_range`" in diagnostic.message
    assert "learning_starts" in diagnostic.message and "net" in diagnostic.message


def test_empty_file_is_a_syntax_error(tmp_path: Path):
    path = tmp_path / "empty.mpnet"
    path.write_text("   \n\n")
    (diagnostic,) = check_file(path).diagnostics
    assert diagnostic.code == "E001" and "empty" in diagnostic.message


def test_non_utf8_names_the_position():
    (diagnostic,) = check_file(FIXTURES / "E002_not_utf8.mpnet").diagnostics
    assert diagnostic.code == "E002" and (diagnostic.span.line, diagnostic.span.column) == (3, 23)


def test_a_unit_like_word_pair_is_not_a_unit(tmp_path: Path):
    path = tmp_path / "units.mpnet"
    path.write_text("skill a {\n    world surface\n    param speed = 20 mm/mm/s\n}\n")
    codes = {(d.span.line, d.code) for d in check_file(path).diagnostics}
    assert (3, "E011") in codes  # `mm` after the `/` is read as a name, which is unknown


def test_the_caret_stands_under_the_span_after_wide_characters():
    from amp_dsl.lang.diagnostics import Diagnostic
    from amp_dsl.lang.nodes import Span
    from amp_dsl.lang.report import format_text

    text = 'until 按压 > 1 N or forse.z > 2 N -> failure "压"\n'
    column = text.index("forse") + 1
    found = Diagnostic("s.mpnet", Span(1, column, 1, column + len("forse.z")), "E011", "unknown name `forse.z`")
    line, caret = format_text([found], {"s.mpnet": text}).splitlines()[1:]
    assert caret == " " * (len("   1 | ") + column - 1 + 2) + "^~~~~~~"  # the two CJK characters take two columns each


def _the_callers_e050(folder: Path, used: str, limits: str):
    """The one E050 of `top.mpnet`, a skill whose only state (line 9) calls `used` (from `USED.mpnet` in
    `folder`) under `limits`; the used skill itself has none."""
    (folder / "top.mpnet").write_text(f"skill top {{\n    world surface\n    use {used} from \"{used}.mpnet\"\n"
                                      f"    limits {{\n{limits}    }}\n    start {used}\n    call {used} {{\n"
                                      "        on success -> success\n    }\n}\n")
    assert not [d for d in check_file(folder / f"{used}.mpnet").diagnostics if d.code == "E050"]
    (found,) = [d for d in check_file(folder / "top.mpnet").diagnostics if d.code == "E050"]
    assert found.span.line == 9
    return found


def test_a_sub_skills_speed_and_a_skill_it_calls_are_held_to_the_callers_limits(tmp_path: Path):
    """E050 at a call reaches through nested calls and covers `speed`, naming the file as it is used and the
    line the `speed` is written on."""
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "fast.mpnet").write_text("""skill fast {
    world surface
    limits {
        velocity 200 mm/s
    }
    defaults {
        a, b, c: position 0 rad
    }
    start move
    primitive move {
        speed x: 90 mm/s
        x, y, z: position 0 mm
        timeout 1 s -> success
    }
}
""")
    (tmp_path / "mid.mpnet").write_text("""skill mid {
    world surface
    use fast from "lib/fast.mpnet"
    start fast
    call fast {
        on success -> success
    }
}
""")
    found = _the_callers_e050(tmp_path, "mid", "        velocity 50 mm/s\n        time 10 s\n")
    assert "`call mid` -> `fast` runs lib/fast.mpnet:11" in found.message and "speed of axis x" in found.message
    assert "90 mm/s" in found.message and "50 mm/s" in found.message


def test_a_sub_skills_world_positions_are_held_to_the_callers_workspace(tmp_path: Path):
    """E050 at a call: a used skill's position set-point in the world frame outside the caller's `workspace`
    (its own has none), naming where it is written; a position in another frame is left to the runtime."""
    (tmp_path / "reach.mpnet").write_text("""skill reach {
    world surface
    frame top = object table.top
    defaults {
        a, b, c: position 0 rad
    }
    start out
    primitive out {
        frame world fixed
        x: position 900 mm
        y: position 0 mm
        z: position 300 mm
        timeout 1 s -> near
    }
    primitive near {
        frame top fixed
        x: position 900 mm
        y, z: position 0 mm
        timeout 1 s -> success
    }
}
""")
    found = _the_callers_e050(tmp_path, "reach", "        time 10 s\n        workspace (300 mm, -300 mm, 100 mm) to "
                              "(800 mm, 300 mm, 500 mm)\n")
    assert "`call reach` runs reach.mpnet:10, whose position on axis x in `out` reaches 900 mm" in found.message
    assert "workspace limit (300 to 800 mm on x)" in found.message




def _caller(name: str, used: str, given: str, limits: str = "") -> str:
    """A skill that uses `used` with `given` (its `with` on line 3) and calls it."""
    return (f"skill {name} {{\n    world surface\n    use {used} from \"{used}.mpnet\" with ({given})\n{limits}"
            f"    start {used}\n    call {used} {{\n        on success -> success\n    }}\n}}\n")


def test_a_callers_e050_names_the_value_its_with_gave_and_where(tmp_path: Path):
    """The sub-skill's file says `force push`; the 50 N that passes the caller's limit is in the caller's `with`,
    and through a skill between them, in that one's."""
    (tmp_path / "press.mpnet").write_text(PRESS_SKILL)
    limits = "    limits {\n        force 30 N\n        time 10 s\n    }\n"
    (tmp_path / "top.mpnet").write_text(_caller("top", "press", "push = 50 N", limits))
    (found,) = [d for d in check_file(tmp_path / "top.mpnet").diagnostics if d.code == "E050"]
    assert "runs press.mpnet:14, whose set-point on axis z in `down` reaches 50 N (`push` = 50 N given at " in found.message
    assert found.message.split("given at ")[1].startswith("line 3)")  # the finding is in the caller's file
    (tmp_path / "mid.mpnet").write_text(_caller("mid", "press", "push = p").replace(
        "    world surface\n", "    world surface\n    param p = 10 N\n", 1))
    (tmp_path / "top.mpnet").write_text(_caller("top", "mid", "p = 50 N", limits))
    (found,) = [d for d in check_file(tmp_path / "top.mpnet").diagnostics if d.code == "E050"]
    assert "`call mid` -> `press` runs press.mpnet:14" in found.message
    assert "reaches 50 N (`push` = p = 50 N given at mid.mpnet:4)" in found.message


def test_a_used_skills_own_finding_at_a_value_its_caller_gave_names_the_caller(tmp_path: Path):
    """Checked alone, press.mpnet is clean; under a caller's 150 N its own force limit is passed, at a line
    that says `force push`: the message names the value and the caller's line."""
    (tmp_path / "press.mpnet").write_text(PRESS_SKILL)
    (tmp_path / "top.mpnet").write_text(_caller("top", "press", "push = 150 N"))
    assert not check_file(tmp_path / "press.mpnet").diagnostics
    (found,) = [d for d in check_file(tmp_path / "top.mpnet").diagnostics if d.code == "E050"]
    assert found.file.endswith("press.mpnet") and found.span.line == 14
    assert found.message.endswith(f"beyond the force limit of 100 N (`push` = 150 N given at {tmp_path / 'top.mpnet'}:3)")


def _e050s(path: Path) -> list[str]:
    return [d.message for d in check_file(path).diagnostics if d.code == "E050"]


def test_each_use_of_one_sub_skill_names_its_own_with(tmp_path: Path):
    """Two uses of press.mpnet with the same value, on two lines of one caller and in two callers: each
    finding names the line and file that gave it (the checked sub-skill is not shared between them)."""
    (tmp_path / "press.mpnet").write_text(PRESS_SKILL)
    limits = "    limits {\n        force 30 N\n        time 10 s\n    }\n"
    twice = _caller("top", "p1", "push = 50 N", limits).replace('"p1.mpnet"', '"press.mpnet"').replace(
        "    use p1", '    use p2 from "press.mpnet" with (push = 50 N)\n    use p1', 1).replace(
        "        on success -> success\n", "        on success -> p2\n    }\n    call p2 {\n        on success -> success\n", 1)
    (tmp_path / "top.mpnet").write_text(twice)
    assert sorted(m.split("given at ")[1][:len("line 3")] for m in _e050s(tmp_path / "top.mpnet")) == [
        "line 3", "line 4"]
    for caller in ("m1", "m2"):
        (tmp_path / f"{caller}.mpnet").write_text(_caller(caller, "press", "push = 50 N", limits))
    (tmp_path / "both.mpnet").write_text(_caller("both", "m1", "").replace(" with ()", "").replace(
        "    use m1", '    use m2 from "m2.mpnet"\n    use m1', 1).replace(
        "        on success -> success\n", "        on success -> m2\n    }\n    call m2 {\n        on success -> success\n", 1))
    found = {d.file.split("/")[-1]: d.message for d in check_file(tmp_path / "both.mpnet").diagnostics if d.code == "E050"}
    assert all("given at line 3)" in found[name] for name in ("m1.mpnet", "m2.mpnet"))
    press = [d.message for d in check_file(tmp_path / "both.mpnet").diagnostics if d.file.endswith("press.mpnet")]
    assert press == []  # within its own limits: only the callers' are passed


def test_a_with_value_names_only_what_the_value_reads_once_and_what_it_comes_to(tmp_path: Path):
    """A learned range names the params of its range, not of its base; a step the decision rate it is
    multiplied by; a residual with its base both, each once; a `speed` its own line; an expression of the
    caller's params what it comes to; a refused value (E030) nothing, since the default stands; a limit
    given by the caller and a param defined through a given one are named too."""
    (tmp_path / "sub.mpnet").write_text("""skill sub {
    world surface
    param push = 10 N
    param lim = 10 N
    param st = 1 mm
    param r = 10 Hz
    param v = 10 mm/s
    param fl = 1000 N
    param twice = push * 2
    limits {
        force fl
        velocity 1000 mm/s
        time 10 s
    }
    defaults {
        a, b, c: position 0 rad
    }
    start s
    adaptive primitive s {
        speed x: v
        x: step in [-st, st]
        y: position 0 mm
        z: force lim with residual force in [-push, push]
        timeout 1 s -> success
        learn {
            observe force.z
            reward 0
            rate r
            success time > 0.5 s
        }
    }
    primitive t {
        x, y: position 0 mm
        z: force twice
        timeout 1 s -> success
    }
}
""")
    limits = "    limits {\n        force 30 N\n        velocity 100 mm/s\n        time 10 s\n    }\n"
    (tmp_path / "top.mpnet").write_text(_caller("top", "sub", "push = 20 N * 3, lim = 50 N, r = 200 Hz, v = 300 mm/s",
                                                limits))
    found = _e050s(tmp_path / "top.mpnet")
    assert any("learned range on axis z in `s` reaches 60 N (`push` = 20 N * 3 = 60 N given at line 3)," in m
               for m in found)
    assert any("set-point with its residual on axis z in `s` reaches 110 N (`lim` = 50 N, `push` = 20 N * 3 = 60 N "
               "given at line 3)," in m for m in found)
    assert any("sub.mpnet:21, whose step per decision at the decision rate on axis x in `s` reaches 200 mm/s "
               "(`r` = 200 Hz given at line 3)," in m for m in found)
    assert any("sub.mpnet:20, whose speed of axis x in `s` reaches 300 mm/s (`v` = 300 mm/s given at line 3)"
               in m for m in found)
    assert any("whose set-point on axis z in `t` reaches 120 N (`push` = 20 N * 3 = 60 N given at line 3)" in m
               for m in found)
    assert all(m.count("`push` =") <= 1 for m in found)
    (tmp_path / "top.mpnet").write_text(_caller("top", "sub", "push = 5 mm, fl = 10 N, lim = 50 N"))
    found = check_file(tmp_path / "top.mpnet").diagnostics
    assert [d.code for d in found if d.file.endswith("top.mpnet") and d.is_error] == ["E030"]
    (beyond,) = [d.message for d in found if d.code == "E050" and "set-point on axis z reaches 50 N" in d.message]
    assert beyond.endswith("beyond the force limit of 10 N (`lim` = 50 N, `fl` = 10 N given at "
                           f"{tmp_path / 'top.mpnet'}:3)") and "`push`" not in beyond


def test_a_finding_about_a_whole_primitive_names_no_value_and_is_reported_once(tmp_path: Path, capsys):
    """W100 and W102 are about a primitive, not a value in it: checked through a caller's `with` they read
    as checked alone, so checking both files shows each once."""
    (tmp_path / "sub.mpnet").write_text(PRESS_SKILL.replace("        timeout 1 s -> success\n", "        until force.z > push -> success\n").replace(
        "}\n}\n", "}\n    primitive orphan {\n        x, y: position 0 mm\n        z: force push\n"
        "        timeout 1 s -> success\n    }\n}\n"))
    (tmp_path / "top.mpnet").write_text(_caller("top", "sub", "push = 20 N", "    limits {\n        time 10 s\n    }\n"))
    from amp_dsl.cli import run

    warnings = [d for d in check_file(tmp_path / "top.mpnet").diagnostics if d.code in ("W100", "W102")]
    assert sorted(d.code for d in warnings) == ["W100", "W102"] and not any("given at" in d.message for d in warnings)
    assert run(["check", str(tmp_path / "top.mpnet"), str(tmp_path / "sub.mpnet")]) == 0
    assert "2 files checked: 0 errors, 2 warnings" in capsys.readouterr().err


def test_the_values_behind_a_finding_are_named_however_it_is_laid_out_and_whatever_it_compares(tmp_path: Path):
    """A `uniform` spread over lines names the end given; W104 beyond the force limit names the limit's value
    too; W109 (about a line's axis) and W104 for a repeated condition name nothing, so checking both files
    shows each once; an intermediate skill's call names where the value its own `with` passes on came from."""
    (tmp_path / "sub.mpnet").write_text("""skill sub {
    world surface
    param lo = 1 mm
    param hi = 2 mm
    param th = 5 N
    param fl = 100 N
    param v = 10 mm/s
    limits {
        force fl
        time 10 s
    }
    randomize {
        start.x ~ uniform(
            lo,
            hi)
    }
    defaults {
        a, b, c: position 0 rad
    }
    start down
    primitive down {
        speed x: v
        x: velocity v
        y: position 0 mm
        z: force 1 N
        until force.z > th -> success
        until force.z > th -> failure
        timeout 1 s -> success
    }
}
""")
    (tmp_path / "top.mpnet").write_text(_caller("top", "sub", "lo = 5 mm, th = 50 N, fl = 20 N, v = 20 mm/s"))
    found = {d.code: d.message for d in check_file(tmp_path / "top.mpnet").diagnostics if d.file.endswith("sub.mpnet")}
    assert found["E023"].endswith(f"(`lo` = 5 mm given at {tmp_path / 'top.mpnet'}:3)")
    beyond, repeated = sorted(d.message for d in check_file(tmp_path / "top.mpnet").diagnostics if d.code == "W104")
    assert "the same condition on line 26" in repeated and "given at" not in repeated
    assert beyond.endswith(f"(`th` = 50 N, `fl` = 20 N given at {tmp_path / 'top.mpnet'}:3)")
    assert "given at" not in found["W109"]
    (tmp_path / "mid.mpnet").write_text(_caller("mid", "press", "push = p", "    limits {\n        force fl\n"
                                                "        time 10 s\n    }\n").replace(
        "    world surface\n", "    world surface\n    param fl = 300 N\n    param p = 10 N\n", 1))
    (tmp_path / "press.mpnet").write_text(PRESS_SKILL)
    (tmp_path / "top.mpnet").write_text(_caller("top", "mid", "fl = 20 N, p = q").replace(
        "    world surface\n", "    world surface\n    param q = 50 N\n", 1))
    (found,) = [d for d in check_file(tmp_path / "top.mpnet").diagnostics if d.code == "E050"]
    assert Path(found.file).name == "mid.mpnet" and found.message.endswith(
        "reaches 50 N (`push` = p = 50 N given at line 5), beyond this skill's force limit of 20 N, which bounds its "
        f"sub-skills too (`p` = q = 50 N, `fl` = 20 N given at {tmp_path / 'top.mpnet'}:4)")


WORKSPACE_SKILL = """skill edge {{
    world surface
    limits {{
        time 10 s
        workspace (0.3 m, -0.3 m, 0.1 m) to (0.7 m, 0.3 m, 0.5 m)
    }}
    defaults {{
        a, b, c: position 0 rad
    }}
    start p
    adaptive primitive p {{
        frame world fixed
        x: {x}
        y: position 0 mm
        z: position 300 mm
        timeout 1 s -> success
        learn {{
            observe force.x
            reward 0
            success time > 0.5 s
        }}
    }}
}}
"""


@pytest.mark.parametrize("x, outside", [
    ("position 700 mm with residual position in [-1, 1] mm", "701 mm"),
    ("position 70 cm with residual position in [-1, 0] mm", None),  # 700 mm is 0.7000000000000001 m: on the edge
    ("position 900 mm with residual position in [-250, -200] mm", None),  # the base alone is never commanded
    ("position 900 mm with residual position in [-250, 10] mm", "910 mm"),
    ("position in [400, 700.001] mm", "700.001 mm"),
])
def test_the_workspace_holds_what_a_position_can_command_however_its_length_is_written(x: str, outside):
    found = [d.message for d in check_text(WORKSPACE_SKILL.format(x=x), "edge.mpnet").diagnostics if d.code == "E050"]
    assert found == ([] if outside is None else [f"the position on axis x reaches {outside} in the world frame, "
                                                  "outside the workspace limit (300 to 700 mm on x)"])
