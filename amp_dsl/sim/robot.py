"""The KUKA LBR iiwa 14 from pybullet_data under torque control, with its TCP kinematics.

Model traps handled here (measured, see the project's PyBullet notes): joint
damping of 0.5 that the dynamics functions ignore is set to 0; default motors
are switched off before torque control; the Jacobian point is given from the
link frame; the model has no flange frame, so the flange is placed
`FLANGE_OFFSET_M` along joint 7's axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from amp_dsl.sim.physics import (
    Physics,
    pybullet,  # imported quietly there
)
from amp_dsl.transforms import Pose, quat_to_matrix, rotvec

URDF = "kuka_iiwa/model.urdf"
JOINTS = 7
LAST_LINK = 6
FLANGE_OFFSET_M = 0.045
EFFORT_LIMIT_NM = 300.0
#: a comfortable elbow-up posture, also the null-space rest posture (rad)
REST_POSTURE = np.array([0.0, 0.55, 0.0, -1.45, 0.0, 1.15, 0.0])


@dataclass
class RobotState:
    """The robot in one control tick (world axes), as the controller needs it."""

    q: np.ndarray
    dq: np.ndarray
    tcp_p: np.ndarray
    tcp_r: np.ndarray
    jacobian: np.ndarray        # 6x7 at the TCP
    mass: Optional[np.ndarray]  # 7x7, when asked for
    bias: Optional[np.ndarray]  # 7: gravity + Coriolis and centrifugal torques, when asked for
    part_wrench: Optional[np.ndarray]  # world wrench at the TCP that carries the held part's weight


class Iiwa:
    """Joint state, kinematics and torque command of the robot; `tcp_local` is the TCP in the last link's frame."""

    def __init__(self, physics: Physics, tcp_local: Pose):
        self.physics = physics
        c = physics.client
        self.c = c
        self.body = c.loadURDF(URDF, basePosition=[0, 0, 0], useFixedBase=True,
                               flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        self.joints = list(range(JOINTS))
        limits = [c.getJointInfo(self.body, j)[8:10] for j in self.joints]
        self.lower = np.array([lo for lo, _ in limits])
        self.upper = np.array([hi for _, hi in limits])
        for j in self.joints:
            c.changeDynamics(self.body, j, jointDamping=0.0, linearDamping=0.0, angularDamping=0.0)
        c.setJointMotorControlArray(self.body, self.joints, pybullet.VELOCITY_CONTROL, forces=[0.0] * JOINTS)
        self.tcp_local = tcp_local
        self._tcp_point = list(tcp_local.p)
        self._zeros = [0.0] * JOINTS
        # bound once: BulletClient wraps every attribute access in a new partial
        self._joint_states = c.getJointStates
        self._link_state = c.getLinkState
        self._jacobian = c.calculateJacobian
        self._mass_matrix = c.calculateMassMatrix
        self._inverse_dynamics = c.calculateInverseDynamics
        self._motor = c.setJointMotorControlArray
        self._quat_matrix = c.getMatrixFromQuaternion

    # ---- state ----------------------------------------------------------------

    def link_pose(self) -> Pose:
        state = self._link_state(self.body, LAST_LINK, computeForwardKinematics=True)
        return Pose(state[4], quat_to_matrix(state[5]))

    def tcp_pose(self) -> Pose:
        return self.link_pose().compose(self.tcp_local)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """6x7 geometric Jacobian (linear rows first) of the TCP, in world axes."""
        lin, ang = self._jacobian(self.body, LAST_LINK, self._tcp_point, q.tolist(), self._zeros, self._zeros)
        return np.array(lin + ang)

    def state(self, part_offset: np.ndarray, part_mass: float, with_dynamics: bool = True) -> RobotState:
        """Everything of one tick in a few batched calls; `part_offset` is the part's centre of
        mass relative to the TCP in the last link's frame; mass matrix and bias torques only
        `with_dynamics`."""
        states = self._joint_states(self.body, self.joints)
        q_list = [s[0] for s in states]
        dq_list = [s[1] for s in states]
        link = self._link_state(self.body, LAST_LINK, computeForwardKinematics=True)
        link_r = np.array(self._quat_matrix(link[5])).reshape(3, 3)
        tcp_p = link_r @ self.tcp_local.p + link[4]
        tcp_r = link_r @ self.tcp_local.r
        lin, ang = self._jacobian(self.body, LAST_LINK, self._tcp_point, q_list, self._zeros, self._zeros)
        jac = np.array(lin + ang)
        part_wrench = None
        if part_mass:
            # the part's weight carried at the TCP: the force m g up and its moment about the TCP
            rx, ry, rz = (link_r @ part_offset).tolist()
            lift = part_mass * 9.81
            part_wrench = np.array((0.0, 0.0, lift, ry * lift, -rx * lift, 0.0))
        mass = bias = None
        if with_dynamics:
            mass = np.array(self._mass_matrix(self.body, q_list))
            bias = np.array(self._inverse_dynamics(self.body, q_list, dq_list, self._zeros))
        return RobotState(np.array(q_list), np.array(dq_list), tcp_p, tcp_r, jac, mass, bias, part_wrench)

    # ---- command ----------------------------------------------------------------

    def command(self, torques: np.ndarray) -> None:
        limit = EFFORT_LIMIT_NM
        tau = [limit if t > limit else -limit if t < -limit else t for t in torques.tolist()]
        self._motor(self.body, self.joints, pybullet.TORQUE_CONTROL, forces=tau)

    def set_joints(self, q: np.ndarray) -> None:
        for j, value in zip(self.joints, q):
            self.c.resetJointState(self.body, j, float(value), 0.0)

    def place(self, target: Pose, iterations: int = 200) -> np.ndarray:
        """Joint angles putting the TCP at `target` (damped least squares from the rest posture)."""
        q = REST_POSTURE.copy()
        for _ in range(iterations):
            self.set_joints(q)
            current = self.tcp_pose()
            error = np.concatenate((target.p - current.p, rotvec(target.r @ current.r.T)))
            if np.linalg.norm(error[:3]) < 1e-7 and np.linalg.norm(error[3:]) < 1e-7:
                break
            jac = self.jacobian(q)
            step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(6), error)
            null = (np.eye(JOINTS) - np.linalg.pinv(jac) @ jac) @ (REST_POSTURE - q) * 0.1
            q = np.clip(q + step + null, self.lower + 1e-3, self.upper - 1e-3)
        self.set_joints(q)
        return q

