"""The front end stays pure: checking a skill imports neither pybullet nor torch (STYLE.md)."""

from __future__ import annotations

import json
import subprocess
import sys

from conftest import ROOT

HEAVY = ("pybullet", "torch", "stable_baselines3", "sb3_contrib", "gymnasium", "matplotlib")


def test_checking_imports_no_simulation_or_learning_library():
    code = (
        "import json, sys\n"
        "from pathlib import Path\n"
        "from amp_dsl.cli import run\n"
        f"run(['check', {str(ROOT / 'skills')!r}])\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    modules = set(json.loads(done.stdout.splitlines()[-1]))
    assert not {m for m in modules if m.split(".")[0] in HEAVY}
    assert "networkx" not in modules  # only `graph` needs it
