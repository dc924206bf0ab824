"""What a policy must share with the primitive it acts in, and how a difference is said.

A fingerprint (`policy_file.fingerprint`) is a JSON object; these compare two of them key by key
and describe each change in words a skill's author reads (in SI, with units).
"""

from __future__ import annotations

import json
from typing import Optional

#: what a policy must share with the primitive to act in it; its `net`, `normalize` and algorithm describe the
#: policy itself (its tensors are checked against them), so a policy trained with other settings still fits
INTERFACE = ("primitive", "learned_axes", "observe", "rate_hz")


def differences(found: dict, expected: dict, keys: tuple[str, ...] = INTERFACE) -> Optional[str]:
    """What of `keys` (the interface) a fingerprint `found` has differs from the skill's `expected`, or None."""
    changed = [_learned_axes_change(found.get(key), expected[key]) if key == "learned_axes" else
               f"{key}: trained for {json.dumps(found.get(key))}, the skill has {json.dumps(expected[key])}"
               for key in keys if found.get(key) != expected[key]]
    # what the observations compute, where the file records it (files written before it did are not compared)
    if not changed and "observe_meaning" in found and found["observe_meaning"] != expected["observe_meaning"]:
        moved = [text for text, was, now in zip(expected["observe"], found["observe_meaning"],
                                                expected["observe_meaning"]) if was != now]
        changed.append("observe: " + ", ".join(f"`{text}`" for text in moved) + " now computes other values "
                       "(a param, signal or frame it reads has changed)")
    # the frame the actions and observations are in, where the file records it
    was, now = found.get("task_frame"), expected["task_frame"]
    if was is not None and was != now:
        if not isinstance(was, dict) or (was.get("frame"), was.get("tracking")) != (now["frame"], now["tracking"]):
            where = f"`{was.get('frame')} {was.get('tracking')}`" if isinstance(was, dict) else json.dumps(was)
            changed.append(f"task frame: trained in {where}, the primitive acts in `{now['frame']} {now['tracking']}`")
        else:
            changed.append(f"task frame: `{now['frame']}` is declared otherwise than it was in training (its object, "
                           "offset or parent has changed)")
    return "; ".join(changed) or None


#: the SI unit of a learned range, by its kind, on a translation and on a rotation
_SI_UNITS = {"position": ("m", "rad"), "velocity": ("m/s", "rad/s"), "force": ("N", "Nm")}


def _learned_axes_change(found, expected: list[dict]) -> str:
    """Which learned axes differ and how, in SI (`x: trained for velocity in [-0.01, 0.01] m/s, ...`)."""
    def described(axis: dict) -> str:
        low, high = axis.get("low"), axis.get("high")
        numbers = all(isinstance(v, (int, float)) for v in (low, high))
        bounds = f"[{low:g}, {high:g}]" if numbers else f"[{low}, {high}]"
        units = _SI_UNITS.get(axis.get("kind"))
        unit = f" {units[axis.get('axis') not in ('x', 'y', 'z')]}" if units and numbers else ""
        return f"{'residual ' if axis.get('residual') else ''}{axis.get('kind')} in {bounds}{unit}"

    try:
        was = {a["axis"]: a for a in found}
    except (TypeError, KeyError):
        return f"learned_axes: trained for {found!r}, the skill has {expected!r}"
    now = {a["axis"]: a for a in expected}
    if list(was) != list(now):
        return f"learned axes: trained for {', '.join(was) or 'none'}, the skill learns {', '.join(now)}"
    return "; ".join(f"learned axis {axis}: trained for {described(was[axis])}, the skill has "
                     f"{described(now[axis])}" for axis in now if was[axis] != now[axis])
