"""The set-points of one primitive activation: what each axis asks of the controller, tick by tick.

Arrays in task-frame axes: `x` position targets (on velocity axes, the
moving target the controller advances; on followed axes the segment's pose),
`v` velocity targets (on followed axes the segment's velocity, fed forward),
`a` accelerations fed forward (on followed axes the segment's), `f` force and
torque targets, `extra` a feed-forward wrench (a learned force on a motion
axis). Every target starts at the TCP's coordinates in the
primitive's own frame, so a primitive starts from where the TCP is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from amp_dsl.runtime.expressions import Signals
from amp_dsl.runtime.frames import carried
from amp_dsl.runtime.program import AXES, DT, CompiledPrimitive
from amp_dsl.transforms import Pose


#: the five target arrays in one record, which the control loop's compiled command takes whole
SETPOINT_STATE = np.dtype([("x", "f8", 6), ("v", "f8", 6), ("a", "f8", 6), ("f", "f8", 6), ("extra", "f8", 6)])


@dataclass
class FollowedPath:
    """A trajectory segment as one primitive follows it: per control tick from the primitive's start, the
    pose (`coordinates`, n x 6, task frame: m, rad), velocity (`velocities`, n x 6, m/s; rotations 0)
    and acceleration (`accelerations`, likewise, m/s^2) of the segment, the axes that follow it, its
    duration (s) and its phase (a one-entry list shared with the signals, `Signals.segments`)."""

    axes: tuple[int, ...]
    coordinates: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    duration: float
    phase: list


class Setpoints:
    def __init__(self, prim: CompiledPrimitive, current: np.ndarray, s: Signals):
        """`current`: the TCP's coordinates in the task frame (m, rad) when the primitive starts."""
        model = prim.model
        self.state = np.zeros(1, SETPOINT_STATE)
        self.x, self.v, self.a, self.f, self.extra = (self.state[name][0] for name in ("x", "v", "a", "f", "extra"))
        self.x[:] = current
        self.offset = np.zeros(6)          # a residual's accumulated or held offset of a motion target
        self.modes = [model.axes[a].mode for a in AXES]
        self._moving_targets = np.array([mode in ("velocity", "force") for mode in self.modes])
        self.learning = prim.learning
        self.learned: list[Optional[float]] = [None] * 6
        # constant set-points are written once; time-dependent ones every tick (`expression_axes`); residuals
        # are combined with their base every tick (`learned_axes`); a learned set-point without a base is
        # written when it is decided (`held_axes`: a decision comes before the first tick's torques), and
        # `step` axes move at decisions only
        self.expression_axes: list = []
        self.learned_axes: list[tuple[int, str, object]] = []
        self.held_axes: dict[int, np.ndarray] = {}
        self.paths: list[FollowedPath] = []   # followed segments (`follow`), given by the episode
        self.followed = np.zeros(6)            # this tick's followed coordinates: a residual's base
        targets = {"position": self.x, "velocity": self.v, "force": self.f}
        for i, axis in enumerate(AXES):
            cmd, mode, value = model.axes[axis], self.modes[i], prim.setpoints[i]
            if mode == "step":
                continue
            if cmd.learned and not cmd.residual:
                self.held_axes[i] = targets[mode]
                continue
            if cmd.learned:
                self.learned_axes.append((i, cmd.learned_mode, value))
                continue
            if mode == "follow":
                continue
            if cmd.value.expr.kind == "const":
                targets[mode][i] = value(s)
            else:
                self.expression_axes.append((targets[mode], i, value))
        self.changing = bool(self.expression_axes or self.learned_axes)  # whether `update` has work

    def carry(self, before: Pose, after: Pose, angle_ref: np.ndarray) -> None:
        """The task frame moved from `before` to `after` (a `moving` frame): the targets that velocity and force
        axes move are points in the world, re-expressed in the frame where it is now. Left in its coordinates,
        a target would move with a frame that follows the tool, and the TCP would chase it ever faster."""
        moved = self._moving_targets
        if moved.any() and not (np.array_equal(before.p, after.p) and np.array_equal(before.r, after.r)):
            self.x[moved] = carried(self.x, before, after, angle_ref)[moved]

    def follow(self, path: FollowedPath) -> None:
        """Follow a trajectory segment on `path.axes` from this tick on."""
        self.paths.append(path)
        self.changing = True

    def advance_phases(self, time: float) -> None:
        """The followed segments' phases at `time` (s) since the primitive started."""
        for path in self.paths:
            path.phase[0] = min(1.0, time / path.duration)

    def decide(self, action: np.ndarray) -> None:
        """A policy decision: `action` in [-1, 1] per learned axis, held until the next decision."""
        for k, axis in enumerate(self.learning.axes):
            value = axis.value(float(action[k]))
            self.learned[axis.index] = value
            if axis.kind == "step":
                self.x[axis.index] += value
            elif axis.index in self.held_axes:
                self.held_axes[axis.index][axis.index] = value

    def update(self, s: Signals) -> None:
        """This tick's targets from the followed segments, the set-point expressions (`time`) and the
        residuals on their bases."""
        for path in self.paths:
            k = min(int(round(s.time / DT)), len(path.coordinates) - 1)
            for i in path.axes:
                self.followed[i] = self.x[i] = path.coordinates[k, i]
                self.v[i] = path.velocities[k, i]
                self.a[i] = path.accelerations[k, i]
        for target, i, value in self.expression_axes:
            target[i] = value(s)
        for i, kind, base in self.learned_axes:
            mode = self.modes[i]
            learned = self.learned[i]
            value = self.followed[i] if mode == "follow" else base(s) if base is not None else 0.0
            if learned is not None:
                # a residual of the base's kind adds to it; a force on a motion axis feeds forward; a
                # velocity on a position base moves an offset; a position on a velocity base is an
                # offset of the moving target (bounded by its range, unlike an integrated velocity)
                if kind == mode:
                    value += learned
                elif kind == "force":
                    self.extra[i] = learned
                elif kind == "velocity":
                    self.offset[i] += learned * DT
                else:
                    self.x[i] += learned - self.offset[i]
                    self.offset[i] = learned
            if mode in ("position", "follow"):
                self.x[i] = value + self.offset[i]
            elif mode == "velocity":
                self.v[i] = value
            else:
                self.f[i] = value
