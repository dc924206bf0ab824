"""Pathological input gives diagnostics, never a traceback: deep nesting, deep `use` chains, odd files."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest

from amp_dsl.cli import run
from amp_dsl.graph.build import build_graph, to_json
from amp_dsl.lang.checker.skill import MAX_USE_DEPTH
from amp_dsl.lang.files import MAX_FILE_BYTES
from amp_dsl.lang.formatter import format_source
from amp_dsl.lang.nesting import MAX_DEPTH, MAX_WRITTEN_DEPTH
from amp_dsl.lang.parser import parse
from amp_dsl.lang.printer import expression
from amp_dsl.pipeline import InputError, check_file, check_text, skill_files

LIMITS = "limits { force 50 N  time 60 s }"


def skill(condition: str = "force.z > 1 N", declarations: str = "", name: str = "s", uses: str = "",
          start: str = "p") -> str:
    return (f"skill {name} {{\n    world surface\n    {LIMITS}\n    {declarations}\n    {uses}\n    start {start}\n"
            "    primitive p {\n        frame world fixed\n        x, y, z: velocity 0 mm/s\n"
            f"        a, b, c: velocity 0 deg/s\n        until {condition} -> success\n"
            "        timeout 2 s -> failure\n    }\n}\n")


def nested(kind: str, levels: int) -> str:
    """A condition whose expression nests `levels` levels deep (a comparison on top counts as one)."""
    if kind == "plus":
        return "force.z > " + " + ".join(["1 N"] * (levels - 1))
    if kind == "minus":
        return "force.z > " + "-" * (levels - 2) + "1 N"
    if kind == "not":
        return "not " * (levels - 1) + "true"
    return "force.z > " + "abs(" * (levels - 2) + "1 N" + ")" * (levels - 2)


KINDS = ["plus", "minus", "not", "call"]


@pytest.mark.parametrize("kind", KINDS)
def test_an_expression_nested_500_deep_is_e001(kind: str, tmp_path: Path, capsys):
    text = skill(nested(kind, 500))
    (diagnostic,) = check_text(text).diagnostics
    assert diagnostic.code == "E001" and "split it into `signal`s" in diagnostic.message
    assert parse(text, comments=True)[0] is None  # `fmt` reports the same E001 and writes nothing
    path = tmp_path / "deep.mpnet"
    path.write_text(text)
    assert run(["fmt", "--check", str(path)]) == 1
    assert run(["graph", str(path)]) == 1
    captured = capsys.readouterr()
    assert (captured.out + captured.err).count("error E001") == 2


@pytest.mark.parametrize("kind", KINDS)
def test_an_expression_at_the_limit_checks_formats_prints_and_graphs(kind: str):
    text = skill(nested(kind, MAX_WRITTEN_DEPTH))
    result = check_text(text)
    assert result.ok and not result.diagnostics
    source, _ = parse(text, comments=True)
    formatted = format_source(source, text)
    assert format_source(parse(formatted, comments=True)[0], formatted) == formatted
    assert to_json(build_graph(result.model))
    assert check_text(skill(nested(kind, MAX_WRITTEN_DEPTH + 1))).diagnostics[0].code == "E001"


def model_depth(expr) -> int:
    """Levels of a checked expression, measured without recursion."""
    deepest, stack = 0, [(expr, 1)]
    while stack:
        node, level = stack.pop()
        deepest = max(deepest, level)
        for key in ("operand", "left", "right", "arg", "expr"):
            child = getattr(node, key, None)
            if child is not None and hasattr(child, "kind"):
                stack.append((child, level + 1))
        stack.extend((child, level + 1) for child in getattr(node, "operands", ()) + getattr(node, "args", ()))
    return deepest


def signal_chain(count: int) -> str:
    return "\n    ".join(["signal s0 = force.z"] + [f"signal s{i} = s{i - 1} + 1 N" for i in range(1, count)])


def test_a_long_chain_of_signals_is_bounded_with_the_signals_counted():
    result = check_text(skill("s999 > 1 N", signal_chain(1000)))
    (diagnostic,) = result.diagnostics
    assert diagnostic.code == "E001" and "counting the signals it reads" in diagnostic.message


def test_the_deepest_accepted_expression_stays_within_the_runtimes_reach():
    count = (MAX_DEPTH - 2) // 2  # each signal adds a sum and a reference
    result = check_text(skill(f"s{count - 1} > 1 N", signal_chain(count)))
    assert result.ok, [d.message for d in result.diagnostics]
    condition = result.model.states["p"].transitions[0].condition.expr
    assert MAX_DEPTH - 3 <= model_depth(condition) <= MAX_DEPTH
    assert to_json(build_graph(result.model))  # the serialiser's own depth limit is not reached


def write_chain(folder: Path, depth: int, condition: str = "force.z > 1 N") -> Path:
    """Files c0 .. c<depth>, each using the next; the last one's condition is `condition`."""
    for k in range(depth + 1):
        uses = f'use next from "c{k + 1}.mpnet"\n    call next {{ on success -> p }}' if k < depth else ""
        text = skill(condition if k == depth else "force.z > 1 N", name=f"c{k}", uses=uses,
                     start="next" if k < depth else "p")
        (folder / f"c{k}.mpnet").write_text(text)
    return folder / "c0.mpnet"


def test_a_use_chain_250_files_deep_is_e080_naming_its_start(tmp_path: Path):
    result = check_file(write_chain(tmp_path, 250))
    (diagnostic,) = result.diagnostics
    assert diagnostic.code == "E080" and "starting at `c0.mpnet`" in diagnostic.message
    assert Path(diagnostic.file).name == f"c{MAX_USE_DEPTH - 1}.mpnet"


def test_the_deepest_use_chain_with_the_deepest_expressions_keeps_a_margin_of_stack(tmp_path: Path):
    """At the limit of both, checking needs well under half of Python's default 1000 frames beyond here."""
    root = write_chain(tmp_path, MAX_USE_DEPTH - 1, nested("minus", MAX_WRITTEN_DEPTH))
    frames_here = len(__import__("inspect").stack(0))
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(frames_here + 700)
    try:
        result = check_file(root)
    finally:
        sys.setrecursionlimit(old)
    assert result.ok and not result.diagnostics


def test_a_use_through_a_symbolic_link_loop_is_e002(tmp_path: Path):
    os.symlink(tmp_path / "b.mpnet", tmp_path / "a.mpnet")
    os.symlink(tmp_path / "a.mpnet", tmp_path / "b.mpnet")
    path = tmp_path / "main.mpnet"
    path.write_text(skill(uses='use loop from "a.mpnet"\n    call loop { on success -> p }', start="loop"))
    (diagnostic,) = check_file(path).diagnostics
    assert diagnostic.code == "E002" and "symbolic link loop" in diagnostic.message
    assert (diagnostic.span.line, Path(diagnostic.file).name) == (5, "main.mpnet")


def diamond(folder: Path, depth: int) -> Path:
    """File k uses file k+1 twice, under two names with the same params, and calls both."""
    for k in range(depth + 1):
        uses = ""
        if k < depth:
            uses = (f'use left from "d{k + 1}.mpnet" with (speed = 4 mm/s)\n'
                    f'    use right from "d{k + 1}.mpnet" with (speed = 4 mm/s)\n'
                    "    call left { on success -> right }\n    call right { on success -> p }")
        text = skill("force.z > 1 N", "param speed = 5 mm/s", name=f"d{k}", uses=uses,
                     start="left" if k < depth else "p")
        text = text.replace("x, y, z: velocity 0 mm/s", "x, y: velocity 0 mm/s\n        z: velocity speed")
        (folder / f"d{k}.mpnet").write_text(text)
    return folder / "d0.mpnet"


def test_a_diamond_of_shared_sub_skills_22_deep_is_checked_once_per_file(tmp_path: Path):
    root = diamond(tmp_path, 22)
    start = time.perf_counter()
    result = check_file(root)
    print(f"diamond of depth 22 checked in {time.perf_counter() - start:.3f} s")
    assert result.ok and not result.diagnostics
    model, depth = result.model, 0
    while model.uses:
        assert model.uses["left"] is model.uses["right"]  # one checked model, shared (it is frozen)
        model, depth = model.uses["left"], depth + 1
    assert depth == 22 and model.params["speed"].value == pytest.approx(0.004)


def test_a_finding_met_through_every_path_of_a_diamond_is_kept_once_per_caller_line(tmp_path: Path):
    """Each level uses the next twice, so the leaf is reached along 2^22 paths; its finding at the value its
    caller gave (beyond its own velocity limit) is kept once per `with` line that gave it, not once per path."""
    from amp_dsl.lang.checker.skill import SkillChecker
    from amp_dsl.pipeline import UsedSkills

    root = diamond(tmp_path, 22)
    for file in tmp_path.glob("d*.mpnet"):
        file.write_text(file.read_text().replace("with (speed = 4 mm/s)", "with (speed = 400 mm/s)"))
    source, _ = parse(root.read_text(), str(root))
    _, found = SkillChecker(source.skill, str(root), {}, UsedSkills(), (root.resolve(),)).run()
    leaf = sorted(Path(d.message.rsplit("given at ", 1)[1]).name for d in found if d.file.endswith("d22.mpnet"))
    assert leaf == ["d21.mpnet:5)", "d21.mpnet:6)"] and len(found) < 100  # the two `use` lines of d21


def test_a_shared_sub_skill_reports_a_wrong_override_at_each_caller(tmp_path: Path):
    (tmp_path / "lib.mpnet").write_text(skill(declarations="param speed = 5 mm/s\n    signal v = speed", name="lib",
                                              condition="force.z > 1 N and v > 0 mm/s"))
    uses = ('use one from "lib.mpnet" with (speed = 4 N)\n    use two from "lib.mpnet" with (speed = 4 N)\n'
            "    call one { on success -> two }\n    call two { on success -> p }")
    (tmp_path / "main.mpnet").write_text(skill(uses=uses, start="one"))
    found = check_file(tmp_path / "main.mpnet").diagnostics
    assert [(Path(d.file).name, d.span.line, d.code) for d in found] == [("main.mpnet", 5, "E030"),
                                                                         ("main.mpnet", 6, "E030")]


def test_cycles_are_still_found_with_shared_sub_skills(tmp_path: Path):
    # main uses a and b; a uses b; b uses a: the cycle a -> b -> a is reported wherever it closes
    def text(name, *used):
        uses = "\n    ".join(f'use {u} from "{u}.mpnet"' for u in used)
        calls = "\n    ".join(f"call {u} {{ on success -> p }}" for u in used)
        return skill(name=name, uses=uses + "\n    " + calls, start=used[0] if used else "p")
    (tmp_path / "main.mpnet").write_text(text("main", "a", "b"))
    (tmp_path / "a.mpnet").write_text(text("a", "b"))
    (tmp_path / "b.mpnet").write_text(text("b", "a"))
    result = check_file(tmp_path / "main.mpnet")
    assert result.model is None and "E080" in {d.code for d in result.diagnostics}
    assert all("cycle" in d.message for d in result.diagnostics if d.code == "E080")


@pytest.mark.parametrize("target", ["/dev/zero", "/dev/null"])
def test_a_device_named_on_the_command_line_is_a_usage_error(target: str):
    if not Path(target).exists():
        pytest.skip(f"{target} is not available")
    with pytest.raises(InputError, match="not a regular file"):
        check_file(Path(target))
    assert run(["check", target]) == 2


def test_a_fifo_is_never_opened(tmp_path: Path):
    fifo = tmp_path / "pipe.mpnet"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a regular file"):
        check_file(fifo)
    path = tmp_path / "main.mpnet"
    path.write_text(skill(uses='use p2 from "pipe.mpnet"\n    call p2 { on success -> p }', start="p2"))
    (diagnostic,) = check_file(path).diagnostics
    assert diagnostic.code == "E002" and "not a regular file" in diagnostic.message and diagnostic.span.line == 5
    (tmp_path / "cell.toml").unlink(missing_ok=True)
    os.mkfifo(tmp_path / "cell.toml")
    (tmp_path / "world.mpnet").write_text(skill().replace("world surface", 'world "cell.toml"'))
    assert [d.code for d in check_file(tmp_path / "world.mpnet").diagnostics] == ["E002"]


@pytest.mark.parametrize("command", ["check", "fmt", "graph"])
def test_check_fmt_and_graph_agree_on_a_link_to_nothing_and_a_fifo(tmp_path: Path, command, capsys):
    os.symlink(tmp_path / "nowhere.mpnet", tmp_path / "dangling.mpnet")
    os.mkfifo(tmp_path / "pipe.mpnet")
    assert run([command, str(tmp_path / "dangling.mpnet")]) == 1
    captured = capsys.readouterr()  # check prints its diagnostics on stdout, fmt and graph on stderr
    assert "error E002: cannot read" in (captured.out if command == "check" else captured.err)
    assert run([command, str(tmp_path / "pipe.mpnet")]) == 2
    assert "pipe.mpnet: not a regular file" in capsys.readouterr().err


def test_a_demonstration_that_is_a_fifo_is_e070_and_never_opened(tmp_path: Path):
    os.mkfifo(tmp_path / "demo.csv")
    trajectory = 'trajectory demo = demonstration "demo.csv" { via auto }'
    (tmp_path / "main.mpnet").write_text(skill(declarations=trajectory))
    found = check_file(tmp_path / "main.mpnet").diagnostics
    assert sorted((d.code, d.span.line) for d in found) == [("E070", 4), ("W105", 4)]
    assert "not a regular file" in next(d for d in found if d.code == "E070").message


def test_a_file_above_the_size_cap_is_e002(tmp_path: Path):
    big = tmp_path / "big.mpnet"
    with open(big, "wb") as handle:
        handle.truncate(MAX_FILE_BYTES + 1)  # sparse: no disk space needed
    (diagnostic,) = check_file(big).diagnostics
    assert diagnostic.code == "E002" and "larger than 10 MB" in diagnostic.message
    path = tmp_path / "main.mpnet"
    path.write_text(skill(uses='use huge from "big.mpnet"\n    call huge { on success -> p }', start="huge"))
    (diagnostic,) = check_file(path).diagnostics
    assert (diagnostic.code, diagnostic.span.line, Path(diagnostic.file).name) == ("E002", 5, "main.mpnet")


def test_expanding_a_folder_skips_folders_and_reports_dangling_links(tmp_path: Path, capsys):
    (tmp_path / "x.mpnet").mkdir()
    (tmp_path / "good.mpnet").write_text(skill())
    os.symlink(tmp_path / "nowhere.mpnet", tmp_path / "y.mpnet")
    os.mkfifo(tmp_path / "z.mpnet")
    assert [p.name for p in skill_files([tmp_path])] == ["good.mpnet", "y.mpnet"]
    assert run(["check", str(tmp_path)]) == 1
    captured = capsys.readouterr()
    assert "y.mpnet:1:1: error E002" in captured.out and "2 files checked: 1 error, 0 warnings" in captured.err


def test_a_folder_that_cannot_be_listed_is_e002_and_the_others_are_still_checked(tmp_path: Path, capsys,
                                                                                 monkeypatch):
    (tmp_path / "good.mpnet").write_text(skill())
    (tmp_path / "locked").mkdir()
    (tmp_path / "locked" / "hidden.mpnet").write_text(skill())
    real = os.scandir

    def scandir(path="."):  # as for a folder of mode 000 (root lists every folder)
        if Path(path) == tmp_path / "locked":
            raise PermissionError(13, "Permission denied", str(path))
        return real(path)

    monkeypatch.setattr(os, "scandir", scandir)
    assert run(["check", str(tmp_path)]) == 1
    captured = capsys.readouterr()
    assert f"cannot read the folder `{tmp_path / 'locked'}`: Permission denied" in captured.out
    assert "1 file checked: 1 error" in captured.err
    assert run(["fmt", "--check", str(tmp_path)]) == 2
    assert "its skill files are not checked" in capsys.readouterr().err


def test_printing_a_deep_expression_needs_no_recursion_limit_change():
    source, _ = parse(skill(nested("plus", MAX_WRITTEN_DEPTH)))
    condition = source.skill.items[-1].items[-2].condition
    assert expression(condition).count("+") == MAX_WRITTEN_DEPTH - 2


def test_fmt_keeps_a_trailing_bare_number_apart_from_a_unit_named_axis_on_the_next_line():
    text = skill().replace("x, y, z: velocity 0 mm/s", "x, y: position (1 - 1) mm z: velocity 0 mm/s")
    source, _ = parse(text, comments=True)
    once = format_source(source, text)
    assert "x, y: position (1 - 1)\n        mm, z: velocity 0 mm/s" in once
    assert format_source(parse(once, comments=True)[0], once) == once


DEMO_HEADER = "time_s,x,y,z,qx,qy,qz,qw\n"


def demonstration(samples: int, objects: str = "") -> str:
    rows = "".join(f"{0.1 * k:.1f},0.6,0.0,{0.3 - 0.001 * k:.3f},1,0,0,0\n" for k in range(samples))
    return objects + DEMO_HEADER + rows


@pytest.mark.parametrize("samples, codes", [(9, ["E070", "W105"]), (10, ["W105"])])
def test_a_demonstration_needs_ten_samples(tmp_path: Path, samples, codes):
    (tmp_path / "demo.csv").write_text(demonstration(samples))
    (tmp_path / "main.mpnet").write_text(skill(declarations='trajectory demo = demonstration "demo.csv" { via auto }'))
    found = check_file(tmp_path / "main.mpnet").diagnostics
    assert sorted(d.code for d in found) == codes
    assert all("9 samples; it needs at least 10" in d.message for d in found if d.code == "E070")


@pytest.mark.parametrize("object_line, codes", [("", ["E070", "W105"]), ("# object table 0.6 0 0.1 0 0 0 1\n", ["W105"])])
def test_a_demonstration_relative_to_an_object_frame_needs_that_objects_pose(tmp_path: Path, object_line, codes):
    (tmp_path / "demo.csv").write_text(demonstration(12, object_line))
    declarations = ("frame top = object table.top\n    frame above = top offset (0 mm, 0 mm, 10 mm)\n"
                    '    trajectory demo = demonstration "demo.csv" { relative to above }')
    (tmp_path / "main.mpnet").write_text(skill(declarations=declarations))
    found = check_file(tmp_path / "main.mpnet").diagnostics
    assert sorted(d.code for d in found) == codes
    for d in (d for d in found if d.code == "E070"):  # on the frame it names, with the object it lacks
        assert d.span.line == 6 and "`# object table ...`" in d.message and "relative to above" in d.message


@pytest.mark.parametrize("object_lines, message", [
    ("# object table 0.6 0 0.1 0 0 0 7\n", "demo.csv:1: the quaternion is not of unit length"),
    ("# object table 0.6 0 0.1 0 0 0 1\n# object table 0.7 0 0.1 0 0 0 1\n", "demo.csv:2: a second `# object table`")])
def test_an_object_line_needs_a_unit_quaternion_and_names_each_object_once(tmp_path: Path, object_lines, message):
    (tmp_path / "demo.csv").write_text(demonstration(12, object_lines))
    (tmp_path / "main.mpnet").write_text(skill(declarations='trajectory demo = demonstration "demo.csv" { via auto }'))
    found = check_file(tmp_path / "main.mpnet").diagnostics
    assert sorted(d.code for d in found) == ["E070", "W105"]
    assert message in next(d for d in found if d.code == "E070").message


@pytest.mark.parametrize("scale, codes", [(1.0, ["W105"]), (1000.0, ["E070", "W105"])])
def test_a_demonstration_beyond_the_arms_reach_is_taken_for_millimetres(tmp_path: Path, scale, codes):
    rows = "".join(f"{0.1 * k:.1f},{0.6 * scale:g},0.0,{(0.3 - 0.001 * k) * scale:g},1,0,0,0\n" for k in range(12))
    (tmp_path / "demo.csv").write_text(DEMO_HEADER + rows)
    (tmp_path / "main.mpnet").write_text(skill(declarations='trajectory demo = demonstration "demo.csv" { via auto }'))
    found = check_file(tmp_path / "main.mpnet").diagnostics
    assert sorted(d.code for d in found) == codes
    assert all("demo.csv:2: the TCP at x, y, z = 600, 0, 300 is 670.82 m from the robot's base, beyond the arm's "
               "reach (1.5 m); positions are in metres (written in millimetres?)" in d.message
               for d in found if d.code == "E070")


def test_a_misspelt_unit_read_as_the_next_axis_names_the_unit_it_may_mean():
    text = skill().replace("x, y, z: velocity 0 mm/s", "x, y: velocity 0 mm/s\n        z: position 5 Mm")
    found = {d.code: d for d in check_text(text).diagnostics}
    assert set(found) == {"E011", "E022"}
    assert ("unknown axis `Mm`; if it is the unit of the number before it, the language has no `Mm`: write the "
            "number in `m` (1 Mm = 1e+06 m), or `mm` if that was meant") in found["E011"].message


@pytest.mark.parametrize("setpoint, code, hint", [
    ("z: position 5 kN", "E011", "the language has no `kN`: write the number in `N` (1 kN = 1000 N)"),
    ("z: position 5 KN", "E011", "the language has no `KN`: write the number in `N` (1 KN = 1000 N)"),
    ("z: velocity 5 Mm/s", "E001", "if `Mm/s` is the unit of the number before it, the language has no `Mm/s`"),
    ("z: velocity 5 mm/s\n        until pose.z > 5 nm -> success", "E001", "(1 nm = 1e-09 m)"),
    ("z: velocity 5 mm/s\n        until torque.c > 5 Nmm -> success", "E001", "(1 Nmm = 0.001 Nm)"),
    ("z: velocity 5 mm/s\n        until pose.c > 5 degrees -> success", "E001", "the unit is `deg`"),
    ("z: velocity 5 mm/s\n        until force.z > 0.005 kN -> success",
     "E001", "if `kN` is the unit of the number before it, the language has no `kN`: write the number in `N`"),
    ("z: velocity 5 mm/s\n        until velocity.z > 5 mms -> success", "E001", "the unit is `mm/s`"),
    ("z: velocity 5 mm/s\n        until force.z > 5 mN -> success", "E001", "(1 mN = 0.001 N)"),
])
def test_a_unit_the_language_does_not_spell_is_named_with_how_to_write_it(setpoint, code, hint):
    """A prefixed unit is never answered with its base (`5 kN` read as `5 N` would be a thousandfold
    error), and the parser's stops at a unit-like word say so too."""
    text = skill().replace("x, y, z: velocity 0 mm/s", f"x, y: velocity 0 mm/s\n        {setpoint}")
    found = [d for d in check_text(text).diagnostics if d.code == code]
    assert found and hint in found[0].message, [d.message for d in check_text(text).diagnostics]
    assert not any(f"the unit is `{u}`" in found[0].message for u in ("N", "Nm", "N/mm", "deg/s"))


@pytest.mark.parametrize("written", ["0.02 kN", "20kN"])
def test_a_unit_read_as_the_next_statement_is_named_where_it_stands(written):
    """`z: force 0.02 kN` before an `until` line: the parser stops a line later, at `(`; the diagnostic is at
    `kN`, with the hint."""
    text = skill("holds_for(force.z > 1 N, 10 ms)").replace("x, y, z: velocity 0 mm/s", "x, y: velocity 0 mm/s")
    text = text.replace("a, b, c: velocity 0 deg/s", f"a, b, c: velocity 0 deg/s\n        z: force {written}")
    (found,) = check_text(text).diagnostics
    line = text.splitlines()[found.span.line - 1]
    assert found.code == "E001" and line[found.span.column - 1:found.span.end_column - 1] == "kN"
    assert "write the number in `N` (1 kN = 1000 N)" in found.message and "stopped the parser at `(`" in found.message


def test_a_call_without_its_block_is_named_at_the_call():
    text = skill(name="outer", uses='use up from "lib/x.mpnet"', start="up").replace("    primitive p {", "    call up\n    primitive p {")
    (found,) = check_text(text).diagnostics
    assert found.code == "E001" and text.splitlines()[found.span.line - 1].strip() == "call up"
    assert found.message.startswith("`call up` needs its block: `call up { on success -> ... }`, or `call up { }`")


@pytest.mark.parametrize("condition", ["holds_for(force.z > 1 N, 10 ms)", "force.z > 1 N"])
def test_a_unit_after_a_param_is_named_where_it_stands(condition):
    """`z: force press N` before an `until` line: the param carries its unit; the diagnostic is at `N`."""
    text = skill(condition, declarations="param press = 8 N").replace("x, y, z: velocity 0 mm/s",
                                                                      "x, y: velocity 0 mm/s")
    text = text.replace("a, b, c: velocity 0 deg/s", "a, b, c: velocity 0 deg/s\n        z: force press N")
    (found,) = check_text(text).diagnostics
    line = text.splitlines()[found.span.line - 1]
    assert found.code == "E001" and line.strip() == "z: force press N"
    assert line[found.span.column - 1:found.span.end_column - 1] == "N"
    assert found.message.startswith("`N` after `press`: a name's value carries its unit, so write `press` alone")


@pytest.mark.parametrize("line, words", [
    ("stiffness c: 5 Nm/deg",
     "`Nm/deg` is not a unit of the language: write the number in `Nm/rad` (1 Nm/deg = 57.2958 Nm/rad)"),
    ("stiffness z: 5 N/cm", "(1 N/cm = 100 N/m)"),
    ("speed z: 5 m/ms", "(1 m/ms = 1e+06 mm/s)"),
    ("speed z: 5 mm / s", "a unit is written right after its number without a space before `/`"),
])
def test_two_units_that_make_none_are_named_with_the_unit_to_write(line, words):
    text = skill().replace("a, b, c: velocity 0 deg/s", f"a, b, c: velocity 0 deg/s\n        {line}")
    found = [d for d in check_text(text).diagnostics if d.code == "E011"]
    assert found and words in found[0].message, [d.message for d in check_text(text).diagnostics]


def test_a_torque_set_point_is_named_as_a_force_in_nm():
    text = skill().replace("x, y, z: velocity 0 mm/s", "x, y, z: velocity 0 mm/s\n        c: torque 0 Nm")
    (found,) = check_text(text).diagnostics
    assert found.code == "E001"
    assert "a torque on a b c is a `force` set-point in Nm, e.g. `c: force 0 Nm`" in found.message


def test_a_diagnostic_on_a_whole_adaptive_primitive_spans_it_from_adaptive():
    text = skill().replace("    primitive p {", "    adaptive primitive p {")
    found = [d for d in check_text(text).diagnostics if d.code == "E025"]  # no learned axis, no learn block
    assert len(found) == 2
    for d in found:
        assert text.splitlines()[d.span.line - 1][d.span.column - 1:].startswith("adaptive primitive p {")


def test_relative_to_a_built_in_frame_says_what_relative_to_takes(tmp_path: Path):
    (tmp_path / "demo.csv").write_text(demonstration(12))
    (tmp_path / "main.mpnet").write_text(skill(declarations='trajectory demo = demonstration "demo.csv" { '
                                                            'relative to world }'))
    found = check_file(tmp_path / "main.mpnet").diagnostics
    (e011,) = [d for d in found if d.code == "E011"]
    assert "not the built-in `world`" in e011.message and "unknown" not in e011.message


@pytest.mark.parametrize("kernels, codes", [("200", ["W105"]), ("201", ["E023", "W105"]), ("100000", ["E023", "W105"])])
def test_kernels_are_bounded_so_that_a_fit_never_exhausts_memory(tmp_path: Path, kernels, codes):
    (tmp_path / "demo.csv").write_text(demonstration(12))
    trajectory = f'trajectory demo = demonstration "demo.csv" {{ kernels {kernels} }}'
    (tmp_path / "main.mpnet").write_text(skill(declarations=trajectory))
    found = check_file(tmp_path / "main.mpnet").diagnostics
    assert sorted(d.code for d in found) == codes
    assert all("from 1 to 200" in d.message and d.span.line == 4 for d in found if d.code == "E023")


@pytest.mark.parametrize("reason, message", [('"a \\\\ b \\" c"', None), ('"line\\nbreak"', "`\\n`"),
                                             ('"C:\\temp"', "`\\t`"), ('"\\u0000"', "`\\u`")])
def test_a_string_knows_two_escapes_and_names_any_other(reason: str, message):
    text = skill().replace("timeout 2 s -> failure", f"timeout 2 s -> failure {reason}")
    source, found = parse(text, "s.mpnet", comments=True)
    if message is None:
        assert source is not None and reason in format_source(source, text)  # kept as written
        return
    (diagnostic,) = found
    assert diagnostic.code == "E001" and message in diagnostic.message and diagnostic.span.line == 12


def test_a_param_may_read_one_declared_after_it_and_a_circle_is_one_e011():
    forward = skill(declarations="param press = twice\n    param twice = 2 * base\n    param base = 1 N",
                    condition="force.z > press")
    result = check_text(forward, "s.mpnet")
    assert result.ok and result.model.params["press"].value == 2.0
    assert list(result.model.params) == ["press", "twice", "base"]  # in the order written
    circle = skill(declarations="param press = twice\n    param twice = press", condition="force.z > press")
    (found,) = check_text(circle, "s.mpnet").diagnostics
    assert found.code == "E011" and found.message == "param `press` is defined through itself (press -> twice -> press)"


@pytest.mark.parametrize("block, code, message", [
    ("runs 100000000000000000000  success >= 1%", "E023", "`runs` must be a whole number from 1 to 4294967296"),
    ("runs 3  duration <= -1 s", "E023", "verify `duration` must be positive"),
    ("runs 3  peak_force <= 0 N", "E023", "verify `peak_force` must be positive"),
    ("runs 3  runs 4", "E010", "verify `runs` is given twice"),
])
def test_a_verify_block_that_could_never_be_met_is_reported_where_written(block: str, code: str, message: str):
    found = check_text(skill(declarations=f"verify {{ {block} }}"), "s.mpnet").diagnostics
    assert [(d.code, d.message, d.span.line) for d in found] == [(code, message, 4)]


def test_check_file_takes_a_path_as_a_string(tmp_path: Path):
    path = tmp_path / "press.mpnet"
    path.write_text((Path(__file__).parent.parent / "examples" / "hello_press.mpnet").read_text())
    assert check_file(str(path)).ok
    with pytest.raises(InputError, match="no such file"):
        check_file(str(tmp_path / "missing.mpnet"))
