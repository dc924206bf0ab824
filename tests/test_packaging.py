"""The grammar ships inside the package: one copy, loaded from the installed distribution."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from importlib import resources
from pathlib import Path

from conftest import ROOT

from amp_dsl.lang.parser import grammar_text


def test_grammar_is_loaded_from_the_installed_package():
    shipped = resources.files("amp_dsl.grammars").joinpath("mpnet.lark")
    assert shipped.read_text(encoding="utf-8") == grammar_text()
    assert grammar_text() == (ROOT / "grammars" / "mpnet.lark").read_text(encoding="utf-8")
    assert not list((ROOT / "amp_dsl").rglob("*.lark")), "the grammar has one copy, in grammars/"


def test_wheel_contains_the_grammar(tmp_path: Path):
    source = tmp_path / "src"  # a copy, so the build leaves nothing in the checkout
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    for folder in ("amp_dsl", "grammars"):
        shutil.copytree(ROOT / folder, source / folder, ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(tmp_path), str(source)], check=True, capture_output=True)
    (wheel,) = tmp_path.glob("amp_dsl-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "amp_dsl/grammars/mpnet.lark" in names
    assert "amp_dsl/lang/parser.py" in names
