"""Policy files: network weights in safetensors with a JSON header; loading never unpickles.

The header carries a fingerprint of what the policy was trained for (the
primitive's learned axes and ranges, observations, decision rate, algorithm
and network), so that a policy is refused for a primitive that differs.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import numpy as np

from amp_dsl.lang import model as m

FORMAT = "amp_dsl-policy/1"


class PolicyFileError(Exception):
    """A policy file that cannot be used for the primitive (exit 2 at the command line)."""


def fingerprint(skill: m.Skill, prim: m.Primitive) -> dict:
    learn = prim.learn
    return {
        "primitive": prim.name,
        "learned_axes": [{"axis": a, "kind": prim.axes[a].learned_mode, "low": prim.axes[a].low,
                          "high": prim.axes[a].high, "residual": prim.axes[a].residual}
                         for a in prim.learned_axes],
        "observe": [e.text for e in learn.observe],
        "rate_hz": learn.rate,
        "algorithm": learn.algorithm,
        "net": list(learn.net),
        "normalize": learn.normalize,
    }


def save(path: Path, tensors: dict, header: dict) -> None:
    """Write `tensors` (name -> torch tensor) with `header` (JSON-able) as safetensors metadata."""
    from safetensors.torch import save_file

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp),
              metadata={"format": FORMAT, "header": json.dumps(header, sort_keys=True)})
    tmp.replace(path)


def load(path: Path, expected: Optional[dict] = None) -> tuple[dict, dict]:
    """(tensors as numpy arrays, header). Refuses a file of another format or another fingerprint."""
    from safetensors import safe_open
    from safetensors.numpy import load_file

    try:
        with safe_open(str(path), framework="numpy") as handle:
            metadata = handle.metadata() or {}
        tensors = load_file(str(path))
    except FileNotFoundError:
        raise PolicyFileError(f"{path}: no such policy file")
    except Exception as error:  # safetensors raises its own error types for malformed files
        raise PolicyFileError(f"{path}: not a policy file ({type(error).__name__}: {error})")
    if metadata.get("format") != FORMAT:
        raise PolicyFileError(f"{path}: not an amp_dsl policy file")
    header = json.loads(metadata["header"])
    if expected is not None:
        changed = [key for key in expected if header.get("fingerprint", {}).get(key) != expected[key]]
        if changed:
            described = "; ".join(f"{key}: trained for {header.get('fingerprint', {}).get(key)!r}, "
                                  f"the skill has {expected[key]!r}" for key in changed)
            raise PolicyFileError(f"{path} was trained for a different `{expected['primitive']}` ({described}); "
                                  "retrain it with `amp-run train`")
    return {k: np.asarray(v) for k, v in tensors.items()}, header
