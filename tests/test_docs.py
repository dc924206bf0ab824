"""The docs stand alone: they build with mkdocs without a warning, every link and anchor resolves,
they point to no file a user does not have, and every tutorial's skill checks and runs as written."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from markdown.extensions.toc import slugify

from amp_dsl.pipeline import check_file

ROOT = Path(__file__).parents[1]
DOCS = ROOT / "docs"
TUTORIALS = DOCS / "tutorials"
PAGES = sorted(DOCS.rglob("*.md")) + [ROOT / "README.md"]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.M | re.S)


def _anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text())
    out = set()
    for heading in re.findall(r"^#{1,6} (.*)$", text, re.M):
        explicit = re.search(r"\{#([\w-]+)\}\s*$", heading)
        out.add(explicit.group(1) if explicit else slugify(heading.strip(), "-"))
    return out


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_every_link_resolves(page: Path):
    broken = []
    for target in LINK.findall(FENCE.sub("", page.read_text())):
        if re.match(r"[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        destination = (page.parent / path).resolve() if path else page
        if not destination.exists():
            broken.append(target)
        elif anchor and destination.suffix == ".md" and anchor not in _anchors(destination):
            broken.append(target)
    assert broken == []


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_no_page_points_to_a_file_users_do_not_have(page: Path):
    assert re.findall(r"\b(?:LANGUAGE|WORLDS|CLI|STYLE)\.md\b", page.read_text()) == []


def test_the_site_builds_without_a_warning_and_every_skill_block_lexes(tmp_path: Path):
    pytest.importorskip("mkdocs")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
                          cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    errors = [page for page in (tmp_path / "site").rglob("*.html") if 'class="err"' in page.read_text()]
    assert errors == []


@pytest.mark.parametrize("skill", sorted(TUTORIALS.glob("*.mpnet")), ids=lambda p: p.stem)
def test_every_tutorial_skill_checks_clean_and_is_formatted(skill: Path):
    from amp_dsl.lang.formatter import format_source
    from amp_dsl.lang.parser import parse

    assert check_file(skill).diagnostics == []
    text = skill.read_text()
    assert format_source(parse(text, comments=True)[0], text) == text


def _amp_run(*args: str, cwd: Path = ROOT) -> str:
    done = subprocess.run([sys.executable, "-c", "from amp_dsl.cli import main; main()", *args], cwd=cwd,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_tutorial_1_verifies_as_the_page_says():
    import json

    result = json.loads(_amp_run("verify", str(TUTORIALS / "first_insertion.mpnet"), "--json"))
    assert result["holds"] and result["runs"] == 10


def test_tutorial_2_trains_and_runs_its_policy(tmp_path: Path):
    import json

    skill = TUTORIALS / "first_learned.mpnet"
    trained = json.loads(_amp_run("train", str(skill), "--episodes", "4", "--out", str(tmp_path), "--json"))
    assert trained["episodes"] == 4 and Path(trained["policy"]).is_file()
    ran = json.loads(_amp_run("run", str(skill), "--policy", trained["policy"], "--episodes", "1", "--json"))
    assert ran["episodes"][0]["path"][:2] == ["approach", "search"]


def test_tutorial_3_records_its_demonstration_and_follows_it(tmp_path: Path):
    import json

    shutil.copy(TUTORIALS / "first_demonstration.mpnet", tmp_path)
    (tmp_path / "demos").mkdir()
    _amp_run("demo", "record", str(ROOT / "skills" / "gear_teach.mpnet"), "-o", str(tmp_path / "demos" / "gear.csv"))
    ran = json.loads(_amp_run("run", "first_demonstration.mpnet", "--episodes", "2", "--json", cwd=tmp_path))
    assert ran["success_rate"] == 1.0
    # on the shaft where it truly stands: a base believed at its nominal pose let the gear "succeed" in mid-air
    from amp_dsl.runtime.episode import Episode
    from amp_dsl.runtime.policy import choose_policies
    from amp_dsl.runtime.program import compile_skill
    from amp_dsl.runtime.session import open_world

    model = check_file(tmp_path / "first_demonstration.mpnet").model
    world = open_world(model)
    try:
        episode = Episode(compile_skill(model), world, choose_policies(model, "zero"))
        for seed in (0, 1):
            assert episode.run(seed).outcome == "success"
            base = world.objects["gear_base"]
            seat = base.site("seat", base.true_pose)
            tcp = seat.r.T @ (world.robot.tcp_p - seat.p)
            assert np.hypot(tcp[0], tcp[1]) < 1e-4 and tcp[2] < 1e-3, tcp
    finally:
        world.close()
    recorded, committed = ((path / "demos" / "gear.csv").read_text().splitlines() for path in (tmp_path, TUTORIALS))
    assert recorded[:2] == committed[:2] and len(recorded) == len(committed)  # the object line, the columns
    # the same poses; their last digits follow the machine's floating point (numba compiles for the CPU)
    numbers = [np.array([[float(v) for v in line.split(",")] for line in lines[2:]]) for lines in (recorded, committed)]
    assert np.allclose(*numbers, rtol=0, atol=1e-9)
