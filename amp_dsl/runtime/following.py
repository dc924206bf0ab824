"""Trajectories followed in a run: each demonstration fitted once per world, each segment sampled per tick.

A `follow TRAJ.SEGMENT` set-point moves its axes along the segment of a
via-point movement primitive (`movement.py`). The primitive is fitted when
an episode object is made, in the coordinates of the trajectory's
`relative to` frame as it stood when the demonstration was recorded (the
objects' poses written in the demonstration file, this world's sites).
When a following primitive starts, the episode places it (`Plan`) and the
segment is sampled here at every control tick in the primitive's task
frame, so that following costs a table look-up per tick.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.runtime.movement import MovementPrimitive, Plan
from amp_dsl.runtime.program import AXES, DT, CompiledSkill
from amp_dsl.runtime.setpoints import FollowedPath
from amp_dsl.transforms import Pose, coordinates_kernel, quat_matrix_kernel, quat_to_matrix


def fit_movements(program: CompiledSkill, world) -> dict[tuple[int, str], MovementPrimitive]:
    """Every trajectory of the net fitted to its demonstration, keyed by compiled skill and name."""
    fitted: dict[tuple[int, str], MovementPrimitive] = {}

    def visit(skill: CompiledSkill) -> None:
        for name, (demo, objects) in skill.demonstrations.items():
            if (id(skill), name) in fitted:
                continue
            trajectory = skill.model.trajectories[name]

            def recorded(obj: str, site: Optional[str], truth: bool) -> Pose:
                x, y, z, *q = objects[obj]
                pose = Pose(np.array([x, y, z]), quat_to_matrix(q))
                return pose if site is None else world.objects[obj].site(site, pose)
            first = Pose(demo.positions[0], quat_to_matrix(demo.quaternions[0]))
            frame = (skill.frames.pose(trajectory.relative_to, first, recorded) if trajectory.relative_to
                     else Pose.identity())
            via = trajectory.via if trajectory.via == "auto" else trajectory.via[0]
            fitted[(id(skill), name)] = MovementPrimitive.fit(demo, frame, via, trajectory.kernels)
        for sub in skill.calls.values():
            visit(sub)
    visit(program)
    return fitted


def followed_segments(model: m.Primitive) -> dict[tuple[str, str], tuple[int, ...]]:
    """The trajectory segments a primitive follows, with the axes that follow each."""
    out: dict[tuple[str, str], list[int]] = {}
    for i, axis in enumerate(AXES):
        cmd = model.axes[axis]
        if cmd.mode == "follow":
            out.setdefault((cmd.trajectory, cmd.segment), []).append(i)
    return {key: tuple(axes) for key, axes in out.items()}


def followed_path(plan: Plan, segment: str, axes: tuple[int, ...], task: Pose, angle_ref: np.ndarray,
                  phase: list) -> FollowedPath:
    """`segment` of `plan` sampled at every control tick from now to its end, in the task frame."""
    duration = plan.segment_duration(segment)
    begin, end = plan.segment_span(segment)
    ticks = int(math.ceil(duration / DT)) + 1
    t = begin + np.minimum(1.0, np.arange(ticks) * DT / duration) * (end - begin)
    positions, quaternions, world_velocities = plan.sample(segment, t)
    poses = np.empty((ticks, 6))
    rotation = np.empty((3, 3))
    for k in range(ticks):
        quat_matrix_kernel(*quaternions[k], rotation)
        coordinates_kernel(positions[k], rotation, task.p, task.r, angle_ref, poses[k])
    velocities = np.zeros((ticks, 6))
    velocities[:, :3] = world_velocities @ task.r
    # fed forward through the task-space inertia: without it a compliant axis lags its path by m a / k (at
    # 300 N/m, 1.2 mm where a demonstration slows down at its bottleneck)
    accelerations = np.zeros((ticks, 6))
    if ticks > 1:
        accelerations[:-1, :3] = np.gradient(velocities[:, :3], DT, axis=0)[:-1]
    # the last sample is held once the segment has ended: at rest there (the shape modulation's slope at the
    # goal is not zero, and fed forward it would push the TCP on past the goal)
    velocities[-1] = 0.0
    return FollowedPath(axes, poses, velocities, accelerations, duration, phase)
