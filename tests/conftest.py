"""Shared test setup: repository paths, the golden-file regeneration flag, Ctrl-C as a terminal sends it."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

# A suite started in the background by a shell without job control has SIGINT ignored, and so would
# every command it starts; the interrupt tests need it as a terminal delivers it.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

ROOT = Path(__file__).resolve().parent.parent
SKILLS = ROOT / "skills"
EXAMPLES = ROOT / "examples"
SPEC_EXAMPLES = ROOT.parent / "shared" / "spec" / "examples"


def pytest_addoption(parser):
    parser.addoption("--update-golden", action="store_true", default=False,
                     help="rewrite tests/golden/*.json from the current graph output")


@pytest.fixture
def update_golden(request) -> bool:
    return request.config.getoption("--update-golden")


def all_skill_files() -> list[Path]:
    """Every skill of the project: skills/ (with lib/) and examples/."""
    files = sorted(SKILLS.rglob("*.mpnet")) + sorted(EXAMPLES.rglob("*.mpnet"))
    return [p for p in files if not p.name.startswith(".")]


#: a used skill pressing with its param `push`, whose callers give it other values (`use ... with`)
PRESS_SKILL = """skill press {
    world surface
    param push = 10 N
    limits {
        force 100 N
        time 10 s
    }
    defaults {
        a, b, c: position 0 rad
    }
    start down
    primitive down {
        x, y: position 0 mm
        z: force push
        timeout 1 s -> success
    }
}
"""
