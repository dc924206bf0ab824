"""A virtual parallel gripper: the held part fixed to the flange while closed, free once open."""

from __future__ import annotations

import numpy as np

from amp_dsl.sim.physics import (
    Physics,
    pybullet,  # imported quietly there
)
from amp_dsl.sim.robot import LAST_LINK, Iiwa
from amp_dsl.transforms import Pose, matrix_to_quat, quat_to_matrix

#: time for the fingers to open or close (s); `tool.done` turns true after it
STROKE_S = 0.2
#: how far (m) the part may be from its grasp pose for `tool close` to pick it up again
REGRASP_DISTANCE_M = 0.003
CONSTRAINT_FORCE_N = 5000.0


class Gripper:
    """`part_in_link` is the part's base pose in the last link's frame while grasped."""

    def __init__(self, physics: Physics, robot: Iiwa, part: int, part_in_link: Pose):
        self.c = physics.client
        self.robot = robot
        self.part = part
        self.part_in_link = part_in_link
        inertial = self.c.getDynamicsInfo(robot.body, LAST_LINK)
        # constraint frames are given relative to the link's centre of mass
        self.com_in_link = Pose(inertial[3], quat_to_matrix(inertial[4]))
        self.constraint = None
        self.closed = False
        self.done = True
        self._target = True
        self._timer = 0.0
        for link in range(-1, self.c.getNumJoints(robot.body)):
            self.c.setCollisionFilterPair(robot.body, part, link, -1, 0)

    def grasp_now(self) -> None:
        """Hold the part at its grasp pose immediately (episode start)."""
        self._attach()
        self.closed, self.done, self._target, self._timer = True, True, True, 0.0

    def command(self, close: bool) -> None:
        self._target, self.done, self._timer = close, False, 0.0

    def update(self, dt: float) -> None:
        if self.done:
            return
        self._timer += dt
        if self._timer + 1e-12 < STROKE_S:
            return
        if self._target:
            if self._part_within_reach():
                self._attach()
                self.closed = True
        else:
            self._detach()
            self.closed = False
        self.done = True

    def _part_within_reach(self) -> bool:
        link = self.robot.link_pose()
        expected = link.compose(self.part_in_link).p
        actual = np.asarray(self.c.getBasePositionAndOrientation(self.part)[0])
        return float(np.linalg.norm(actual - expected)) < REGRASP_DISTANCE_M

    def _attach(self) -> None:
        self._detach()
        in_com = self.com_in_link.inverse().compose(self.part_in_link)
        self.constraint = self.c.createConstraint(
            self.robot.body, LAST_LINK, self.part, -1, pybullet.JOINT_FIXED, [0, 0, 0],
            parentFramePosition=list(in_com.p), childFramePosition=[0, 0, 0],
            parentFrameOrientation=matrix_to_quat(in_com.r), childFrameOrientation=[0, 0, 0, 1])
        self.c.changeConstraint(self.constraint, maxForce=CONSTRAINT_FORCE_N)

    def _detach(self) -> None:
        if self.constraint is not None:
            self.c.removeConstraint(self.constraint)
            self.constraint = None
