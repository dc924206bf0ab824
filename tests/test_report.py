"""`run --report`: one self-contained HTML page, opened in a real headless browser (Debian's chromium,
which `.ci/run` installs; elsewhere the browser part is skipped unless AMP_REQUIRE_BROWSER is set)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from amp_dsl.cli import run

SIM = Path(__file__).parent / "sim_skills"
BROWSER = next((shutil.which(name) for name in ("chromium", "chromium-browser", "google-chrome")
                if shutil.which(name)), None)


@pytest.fixture(scope="module")
def page(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "press.html"
    assert run(["run", str(SIM / "press.mpnet"), "--episodes", "2", "--seed", "3", "--report", str(out)]) == 0
    return out


def test_the_page_is_self_contained(page: Path):
    text = page.read_text()
    sources = re.findall(r'(?:src|href)="([^"]*)"', text)
    assert len(sources) == 4 and all(s.startswith("data:image/png;base64,") for s in sources)
    assert "<title>press: run report</title>" in text


def _dom(page: Path) -> str:
    if BROWSER is None:
        if os.environ.get("AMP_REQUIRE_BROWSER"):
            pytest.fail("no headless browser (chromium) on this machine")
        pytest.skip("no headless browser (chromium) on this machine")
    done = subprocess.run([BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom", page.as_uri()],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_a_browser_shows_the_table_and_every_picture(page: Path):
    dom = _dom(page)
    assert 'data-pictures-shown="4"' in dom           # two nets and two traces, decoded by the browser
    rows = re.findall(r"<tr><td class=\"num\">(\d+)</td><td class=\"num\">(\d+)</td><td class=\"(\w+)\">(\w+)</td>", dom)
    assert [(n, seed) for n, seed, _, _ in rows] == [("0", "3"), ("1", "4")]
    assert all(css == outcome for _, _, css, outcome in rows)
    assert "Episode 0 (seed 3)" in dom and "Episode 1 (seed 4)" in dom


def test_a_report_that_is_not_html_is_refused_before_the_run(tmp_path: Path, capsys):
    assert run(["run", str(SIM / "press.mpnet"), "--report", str(tmp_path / "r.pdf")]) == 2
    assert "must end in .html" in capsys.readouterr().err
    assert not (tmp_path / "r.pdf").exists()
