"""The `randomize` block sampled at episode start: true object poses, believed poses, start offset."""

from __future__ import annotations

from typing import Optional

import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.runtime.expressions import AXIS_INDEX
from amp_dsl.transforms import Pose, from_abc


def _offset_pose(pose: Pose, offset: np.ndarray) -> Pose:
    """Shift by x y z (m) and turn by a b c (rad) about world axes through the pose's origin."""
    return Pose(pose.p + offset[:3], from_abc(*offset[3:]) @ pose.r)


def sample(entries: tuple[m.RandomEntry, ...], nominal: dict[str, Pose], rng: np.random.Generator,
           spreads: Optional[dict[str, float]] = None):
    """(true poses, believed poses, start offset) for one episode.

    An object without `estimate` entries is believed at its nominal pose; with
    any, at its true pose plus the estimate noise (docs/reference.md section 7).
    `spreads` overrides an entry's spread (curriculum): the standard deviation
    of a normal, the half-width of a uniform around its centre.
    """
    true_offsets = {name: np.zeros(6) for name in nominal}
    estimate_offsets: dict[str, np.ndarray] = {}
    start = np.zeros(6)
    for entry in entries:
        lo, hi = entry.args
        spread = (spreads or {}).get(entry.target)
        if entry.distribution == "normal":
            value = rng.normal(lo, hi if spread is None else spread)
        else:
            if spread is not None:
                centre = (lo + hi) / 2
                lo, hi = centre - spread, centre + spread
            value = rng.uniform(lo, hi)
        i = AXIS_INDEX[entry.axis]
        if entry.scope == "start":
            start[i] += value
        elif entry.scope == "object":
            true_offsets[entry.object][i] += value
        else:
            estimate_offsets.setdefault(entry.object, np.zeros(6))[i] += value
    true = {name: _offset_pose(pose, true_offsets[name]) for name, pose in nominal.items()}
    believed = {name: (_offset_pose(true[name], estimate_offsets[name]) if name in estimate_offsets else pose)
                for name, pose in nominal.items()}
    return true, believed, start
