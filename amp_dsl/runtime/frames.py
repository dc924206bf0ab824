"""Task frames: declared frames of the model evaluated to world poses, and their angle references."""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.transforms import FLIP_X, Pose, coordinates, from_abc

IDENTITY = np.eye(3)
BUILTIN = ("world", "base", "tcp")

#: site(object, site or None, truth) -> world pose of an object (believed or true) or of one of its sites
SiteLookup = Callable[[str, Optional[str], bool], Pose]


class FrameResolver:
    """The frames of one skill: a pure function of the TCP pose and the objects' poses."""

    def __init__(self, frames: dict[str, m.Frame]):
        self.frames = frames
        self.references = {name: self._reference(name) for name in (*frames, *BUILTIN)}

    def root(self, name: str) -> str:
        while name in self.frames and self.frames[name].ref == "frame":
            name = self.frames[name].parent
        return self.frames[name].ref if name in self.frames else name

    def _reference(self, name: str) -> np.ndarray:
        """`C` of R_tcp = R_T Rabc C: tcp-based frames measure angles from themselves,
        all others from their tool-aligned orientation (turned 180 deg about x)."""
        return IDENTITY if self.root(name) == "tcp" else FLIP_X

    def pose(self, name: str, tcp: Pose, site: SiteLookup) -> Pose:
        if name == "world" or name == "base":
            return Pose.identity()  # the robot base stands at the world origin
        if name == "tcp":
            return Pose(tcp.p.copy(), tcp.r.copy())
        frame = self.frames[name]
        if frame.ref == "frame":
            parent = self.pose(frame.parent, tcp, site)
        elif frame.ref in ("object", "truth"):
            parent = site(frame.object, frame.site, frame.ref == "truth")
        else:
            parent = self.pose(frame.ref, tcp, site)
        if frame.offset == (0.0, 0.0, 0.0) and frame.rotate == (0.0, 0.0, 0.0):
            return parent
        return parent.compose(Pose(np.array(frame.offset), from_abc(*frame.rotate)))


def carried(x: np.ndarray, before: Pose, after: Pose, angle_ref: np.ndarray) -> np.ndarray:
    """Coordinates `x` (x y z, a b c) in frame `before`, of the same pose in the world, in frame `after`."""
    target = before.r @ from_abc(*x[3:]) @ angle_ref
    return coordinates(before.p + before.r @ x[:3], target, after.p, after.r, angle_ref)
