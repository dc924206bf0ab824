"""Golden graph JSON for every skill in skills/ and examples/ (regenerate with --update-golden)."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import ROOT, SPEC_EXAMPLES, all_skill_files

from amp_dsl.graph.build import build_graph, to_json
from amp_dsl.pipeline import check_file

GOLDEN = Path(__file__).parent / "golden"
FILES = all_skill_files()


def golden_name(path: Path) -> str:
    return str(path.relative_to(ROOT).with_suffix("")).replace("/", "__") + ".json"


def graph_json(path: Path) -> str:
    result = check_file(path)
    assert result.ok, [f"{d.span.line}: {d.code} {d.message}" for d in result.diagnostics]
    assert not result.diagnostics, [f"{d.span.line}: {d.code} {d.message}" for d in result.diagnostics]
    return to_json(build_graph(result.model))


@pytest.mark.parametrize("path", FILES, ids=[golden_name(p)[:-5] for p in FILES])
def test_graph_matches_golden(path: Path, update_golden: bool):
    golden = GOLDEN / golden_name(path)
    text = graph_json(path)
    if update_golden:
        golden.write_text(text, encoding="utf-8")
    assert golden.exists(), f"{golden.name} is missing; run pytest --update-golden to create it"
    assert text == golden.read_text(encoding="utf-8")


def test_no_stale_golden_files():
    expected = {golden_name(p) for p in FILES}
    assert {p.name for p in GOLDEN.glob("*.json")} <= expected


@pytest.mark.skipif(not SPEC_EXAMPLES.is_dir(), reason="the shared specification is not beside this checkout")
@pytest.mark.parametrize("name", ["han_modular", "peg_spiral", "slot_extraction"])
def test_shared_examples_check_clean_and_match_the_project_copies(name: str):
    shared = check_file(SPEC_EXAMPLES / f"{name}.mpnet")
    ours = check_file(ROOT / "skills" / f"{name}.mpnet")
    assert shared.ok and not shared.diagnostics
    strip = lambda g: to_json(g).replace(str(SPEC_EXAMPLES), "").replace(str(ROOT / "skills"), "")  # noqa: E731
    without_lines = lambda text: "\n".join(l for l in text.splitlines() if '"line"' not in l)  # noqa: E731
    assert without_lines(strip(build_graph(shared.model))) == without_lines(strip(build_graph(ours.model)))


def test_graph_shape_of_han_modular():
    result = check_file(ROOT / "skills" / "han_modular.mpnet")
    g = build_graph(result.model)
    assert g.graph["start"] == "approach"
    assert g.nodes["insert"]["kind"] == "adaptive"
    assert g.nodes["insert"]["axes"]["x"] == {"mode": "velocity", "unit": "m/s", "learned": True,
                                              "learned_mode": "velocity", "low": -0.01, "high": 0.01,
                                              "residual": False, "learned_unit": "m/s"}
    assert g.nodes["approach"]["axes"]["z"]["value"] == pytest.approx(-0.01)
    edges = sorted((d["priority"], v, d["condition"]) for u, v, d in g.edges(data=True) if u == "insert")
    assert edges[0] == (0, "open_gripper", "depth < 0.5 mm")
    assert edges[3] == (3, "failure", "time >= 3 s")
    assert g.number_of_edges("insert", "failure") == 2
