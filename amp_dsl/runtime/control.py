"""Hybrid force/motion control in a task frame: impedance through joint torques, force by admittance.

Every task-frame axis is tracked by the same impedance towards a target
that depends on the axis's kind:

    position: the commanded pose x_c, moved towards the set-point along a trapezoidal path
              (speed at most `speed`, acceleration a_max), with its velocity v_c and acceleration a_c
    velocity: a target moving at the set-point v_d (its rate of change fed forward), leading a blocked TCP by at
              most 6 mm, and by at most (|f_meas| + s) / K (s the store margin, plus K times a learned
              offset's reach): a contact that gives way lets go of no more than s
    force:    a target moving at v = -(f_d - f_meas) / (K_0 T_f), at most at the axis's free-space `speed` v_f,
              leading the TCP by at most min(|f_d| + margin, |f_meas| + s) / K (admittance control; K_0 the
              default stiffness, whatever the axis's own); in free space (no contact read for 30 ms,
              `kernels._seek`) a set-point too small for that to reach v_f seeks:
              v -= sign(f_d) s, s = max(0, min(v_f, |f_d| / (K_0 T_s)) - |f_d| / (K_0 T_f))
    follow:   the followed trajectory's pose x_d and velocity v_d (a feed-forward), tick by tick
    braking:  a primitive begun while the TCP translates as the last one commanded (v_0, per axis the
              smaller of the two where they agree, if faster than BRAKE_FROM) adds to its position and
              velocity axes' targets, and to a force axis's on x y z where v_0 is faster than its speed, the motion
              b, b(0) = v_0 less what a velocity axis's set-point continues (taken over by its target),
              |b| falling at STOP_DECELERATION to 0:
              x_t += b dt, v_t += b, a_t += db/dt (a controlled stop); a turn it commanded the same way
              (faster than BRAKE_TURN_FROM), its angular velocity falling at STOP_ANGULAR_DECELERATION,
              as rates of the angles a b c

    F   = K (x_t - x) + L (d (v_t - v) + a_t)          d_i = 2 z sqrt(K_i / L_ii)
    tau = J^T (R F + W_p) + g(q) + c(q, dq) + N M (k_n (q_rest - q) - d_n dq)

(task frame; L: task-space inertia; N: dynamically consistent null-space
projector). A force axis regulates its force through the target it moves:
in free space it travels at its bounded free-space speed (a set-point below
K_0 T_f v_f with the seek's help, which ends as soon as the axis reads a
contact), on a surface the stretch K (x_t - x) settles where the measured
force equals the set-point, with the time constant T_f K_0 / K (the
admittance is the default stiffness's on every axis: one that grew as the
stiffness fell made soft force axes ring at 250 Hz on the table), and while the
force cannot be reached the target stops at the stretch that pushes with
the set-point plus the margin (no windup). Because every axis tracks its
own target with its own damping, a force axis moves nothing else: in a
steady descent its damping term, which acts through L and would push the
other axes through L's cross terms, is zero. The stiffness term is the skill's true Cartesian stiffness,
so a blocked translation does not tilt the tool (shaping it through L
would); the damping acts through L, which keeps the light wrist stable at
1 kHz (damping unscaled by the task-space inertia made it chatter).
Stiffness and speeds come from the skill or the defaults below. The robot
model used here is the simulated one, so gravity and Coriolis compensation
is exact; the held part's weight is compensated by the wrench W_p that
carries it at the TCP.
"""

from __future__ import annotations

import math

import numpy as np

from amp_dsl.runtime import kernels
from amp_dsl.sim.robot import EFFORT_LIMIT_NM, RobotState

#: default stiffness per axis where the skill gives none: x y z (N/m), a b c (Nm/rad); the upper
#: end of the iiwa's Cartesian impedance range, so that position and velocity set-points are followed
#: closely and a velocity set-point pushes with 5 N per millimetre it lags behind
DEFAULT_STIFFNESS = np.array([5000.0, 5000.0, 5000.0, 300.0, 300.0, 300.0])
DAMPING_RATIO = 1.0
#: position targets are approached with a trapezoidal speed profile: the translation at most at
#: APPROACH_SPEED, each rotation angle at most at APPROACH_ANGULAR_SPEED (a real cell's point-to-point
#: motion; the TCP is not thrown at a far target)
APPROACH_SPEED = 0.05               # m/s
APPROACH_ANGULAR_SPEED = math.radians(30.0)          # rad/s
APPROACH_ACCELERATION = 0.5         # m/s^2
APPROACH_ANGULAR_ACCELERATION = math.radians(300.0)  # rad/s^2
#: a primitive that starts while the TCP translates as the last one commanded, faster than BRAKE_FROM,
#: brakes that motion on its position and velocity axes (and on a force axis on x y z, where it is faster than
#: that axis's own speed) at STOP_DECELERATION (a robot's controlled
#: stop): the targets carry it meanwhile, so the TCP stops within v^2 / (2 STOP_DECELERATION), 0.06 mm
#: from 50 mm/s. Slower, the impedance's own critically damped stop stays within 0.07 mm (from 5 mm/s)
#: and nothing is added. Motion the last primitive did not command (a contact pushing the TCP) and
#: commanded motion the TCP does not make (a blocked axis) are not braked: on each axis the brake is
#: the smaller of the two where they agree in direction
STOP_DECELERATION = 20.0            # m/s^2
BRAKE_FROM = 0.005                  # m/s
#: a turn the last primitive commanded is braked the same way, faster than BRAKE_TURN_FROM, at the
#: approach's angular acceleration: left to the impedance, stopping 20 deg/s moved a held TCP 0.6 mm
STOP_ANGULAR_DECELERATION = math.radians(300.0)      # rad/s^2
BRAKE_TURN_FROM = math.radians(2.0)                  # rad/s
#: force axes: the speed at which they cross free space (a first contact at it stays below 20 N), the
#: time constant of the force loop in contact at the default stiffness (s; T_f K_0 / K at K, the admittance
#: 1 / (K_0 T_f) being the same on every axis), and how much harder than its set-point a force axis
#: may push while it cannot reach it (N, Nm)
FREE_SPEED = 0.01                   # m/s
FREE_ANGULAR_SPEED = math.radians(10.0)              # rad/s
FORCE_TIME_CONSTANT_S = 0.05
#: a set-point too small for the admittance to take it across free space at its speed (|f_d| < K_0 T_f v)
#: seeks there (`kernels.SEEK_BELOW`, `kernels.SEEK_AFTER_S`): its target moves at |f_d| / (K_0 T_s), at most
#: at the speed, so that a first contact grows with the set-point
SEEK_TIME_CONSTANT_S = 0.025
FORCE_MARGIN = np.array([5.0, 5.0, 5.0, 0.5, 0.5, 0.5])
#: how much harder than the wrist reads (plus a force fed forward) the moving target of a velocity (x y z) or force
#: axis may push (N, Nm): a contact that gives way (a latch, an edge) lets go of no more than this, where it
#: let go of the whole stretch the contact had held
STORE_MARGIN = np.array([2.0, 2.0, 2.0, 0.2, 0.2, 0.2])
#: translations never move faster than this share of the velocity limit in force, whatever `speed` says
SPEED_SHARE = 0.5
#: motion errors are saturated (a guard: targets are approached along a bounded path)
MAX_ERROR = np.array([0.02, 0.02, 0.02, 0.2, 0.2, 0.2])
NULL_STIFFNESS, NULL_DAMPING = 16.0, 8.0     # 1/s^2 and 1/s (scaled by the joint-space inertia)
#: a joint this close to its limit (rad) ends the run as a control fault
JOINT_MARGIN = 0.01
#: how far the moving target of a velocity set-point may run ahead of a blocked TCP (m): with the
#: default stiffness a blocked velocity axis pushes with at most 30 N, and it does not leap when freed
VELOCITY_LEAD_M = 0.006
#: axis modes: position, force, velocity (a position target moving at the set-point), follow (a position
#: target moving along a trajectory, with its velocity fed forward)
MOTION, FORCE, VELOCITY, FOLLOW = 0, 1, 2, 3


def taken_over_push(spring: np.ndarray, angles: np.ndarray, force: np.ndarray,
                    stiffness: np.ndarray) -> np.ndarray:
    """How far a primitive's force axes (`force`, a mask) start their targets from the TCP so that they
    push as the arm did on the last tick (`spring`: its stiffness term K (x_t - x), task axes): a
    translation by its share of the push over its stiffness; the angles together, so that the torques
    about the axes they turn (`kernels.angle_torques`) are the push's. Those axes are at right angles only
    while b is 0: turning the angles by d rotates the tool by E d, which pushes with K E d, and the angles
    solve (E_F^T K E_F) d_F = E_F^T spring over the force angles F."""
    offsets = np.zeros(6)
    offsets[:3][force[:3]] = spring[:3][force[:3]] / stiffness[:3][force[:3]]
    turned = np.flatnonzero(force[3:])
    if turned.size:
        axes_t = np.zeros((3, 3))  # E^T, row k: how the torque about task axis k loads each angle
        unit, loads = np.zeros(6), np.zeros(6)
        for k in range(3):
            unit[3:] = np.eye(3)[k]
            kernels.angle_torques(unit, angles, loads)
            axes_t[:, k] = loads[3:]
        e_f = axes_t.T[:, turned]
        gram = e_f.T @ (stiffness[3:, None] * e_f)
        offsets[3 + turned] = np.linalg.solve(gram, e_f.T @ spring[3:])
    return offsets


def axis_speeds(modes: np.ndarray, given: np.ndarray, speed_limit: float) -> np.ndarray:
    """The speed bound of every axis (m/s, rad/s): the skill's `speed` where given (`given`, NaN
    elsewhere), else the approach speed of position axes and the free-space speed of force axes;
    translations at most `SPEED_SHARE` of `speed_limit` (m/s, the velocity limit in force)."""
    defaults = np.where(modes == FORCE, [FREE_SPEED] * 3 + [FREE_ANGULAR_SPEED] * 3,
                        [APPROACH_SPEED] * 3 + [APPROACH_ANGULAR_SPEED] * 3)
    speeds = np.where(np.isnan(given), defaults, given)
    speeds[:3] = np.minimum(speeds[:3], SPEED_SHARE * speed_limit)
    return speeds


class ControlFault(Exception):
    """The robot cannot follow the command (singularity, joint limit, non-finite state)."""


#: the controller's state in one record, which the control loop's compiled command takes whole: the task
#: frame's rotation and angle reference, the gains (`kernels` rows), the approach's accelerations and the
#: stop deceleration, the commanded pose and velocity, the motion being braked (m/s, task axes), the
#: angular velocity commanded and the stiffness term of the last tick (task axes), how long each force
#: axis has read no contact (s, `kernels._seek`), the dynamics terms
#: (`kernels.dynamics_terms`: the 7x12 torque map and the bias torques), the torques of the last tick
#: (Nm), the effort limit (Nm) and the ticks since the dynamics were refreshed
CONTROLLER_STATE = np.dtype([("frame_r", "f8", (3, 3)), ("angle_ref", "f8", (3, 3)),
                             ("gains", "f8", (kernels.GAIN_ROWS, 6)), ("approach", "f8", 4),
                             ("commanded", "f8", 6), ("commanded_velocity", "f8", 6), ("brake", "f8", 6),
                             ("turn", "f8", 3), ("spring", "f8", 6), ("free", "f8", 6),
                             ("jt", "f8", (7, 12)),
                             ("bias", "f8", 7), ("tau", "f8", 7), ("effort", "f8"), ("age", "i8")])


class HybridController:
    """Stateful per primitive: the task frame and gains (`begin`), the position axes' commanded pose,
    and the slowly varying dynamics terms, all views of one record kept for the controller's life
    (`state`, what `tick.command` reads).

    The Jacobian, the task-space inertia, the null-space projector and the
    gravity, Coriolis and held-part torques are refreshed every
    `DYNAMICS_PERIOD` ticks (and when a primitive begins); at assembly speeds
    (tens of mm/s) the arm's configuration changes by well under a millimetre
    in that time, so they change by far less than a percent, while computing
    them is most of a tick's cost. Errors, velocities and forces are read
    every tick.
    """

    DYNAMICS_PERIOD = 20
    SINGULARITY_CHECK_PERIOD = 5  # in refreshes: the condition number needs an SVD

    def __init__(self, rest_posture: np.ndarray, lower: np.ndarray, upper: np.ndarray):
        self.rest = rest_posture
        self.lower = lower
        self.upper = upper
        self.frame_rt = np.eye(3)
        self.r6 = np.zeros((6, 6))
        self.stiffness = DEFAULT_STIFFNESS.copy()
        self.state = np.zeros(1, CONTROLLER_STATE)
        (self.frame_r, self.angle_ref, self.gains, self.approach, self.commanded, self.commanded_velocity, self.brake,
         self.turn, self.spring, self.free, self.jt, self.bias, self.tau) = (self.state[name][0]
                                                                             for name in CONTROLLER_STATE.names[:-2])
        self.age = self.state["age"]  # a view of one entry: age[0]
        self.frame_r[:] = np.eye(3)
        self.angle_ref[:] = np.eye(3)
        self.approach[:] = (APPROACH_ACCELERATION, APPROACH_ANGULAR_ACCELERATION, STOP_DECELERATION,
                            STOP_ANGULAR_DECELERATION)
        self.age[0] = self.DYNAMICS_PERIOD
        self.state["effort"] = EFFORT_LIMIT_NM
        self._no_extra = np.zeros(6)
        self._refreshes = 0

    def begin(self, frame_r: np.ndarray, angle_ref: np.ndarray, modes: np.ndarray, stiffness: np.ndarray,
              current: np.ndarray, speeds: np.ndarray, velocity: np.ndarray,
              reach: np.ndarray | None = None) -> None:
        """A new task frame, axis modes, stiffness and speed bounds (`axis_speeds`), starting at the TCP's
        coordinates `current` and twist `velocity` in the frame (m, rad; m/s, rad/s); `reach`: how far a
        learned offset may move each axis's target at a decision (m, rad), a lead its target may keep in
        free space (`CompiledPrimitive.offset_reach`). The next tick refreshes the dynamics. The motion the
        last primitive commanded and the TCP still makes is braked (`STOP_DECELERATION`,
        `STOP_ANGULAR_DECELERATION`)."""
        commanded = frame_r.T @ (self.frame_r @ (self.commanded_velocity[:3] + self.brake[:3]))
        turned = frame_r.T @ (self.frame_r @ self.turn)
        self.spring[:3] = frame_r.T @ (self.frame_r @ self.spring[:3])  # the last tick's push, new axes
        self.spring[3:] = frame_r.T @ (self.frame_r @ self.spring[3:])
        self.angle_ref[:] = angle_ref
        self.move_frame(frame_r)
        self.stiffness[:] = stiffness
        self.commanded[:] = current
        self.commanded_velocity[:] = 0.0
        self.brake[:] = 0.0
        self.turn[:] = 0.0
        self.free[:] = 0.0
        held = (modes == MOTION) | (modes == VELOCITY)
        # a force axis on x y z brakes motion faster than it may move itself (slower, its admittance takes it
        # over); a torque axis does not: its stiffness stops a turn sooner than the brake would
        pushing = np.zeros(6, bool)
        pushing[:3] = modes[:3] == FORCE
        for part, last, threshold in ((slice(0, 3), commanded, BRAKE_FROM), (slice(3, 6), turned, BRAKE_TURN_FROM)):
            now = velocity[part]
            size = np.minimum(abs(last), abs(now))
            braked = held[part] | (pushing[part] & (size > speeds[part]))
            carried = np.where(braked & (last * now > 0.0), np.sign(now) * size, 0.0)
            if np.linalg.norm(carried) > threshold:
                self.brake[part] = carried
        force = modes == FORCE
        gains = self.gains
        gains[:] = 0.0
        gains[kernels.STIFFNESS] = stiffness
        gains[kernels.POSITION_MASK] = modes == MOTION
        gains[kernels.VELOCITY_MASK] = modes == VELOCITY
        gains[kernels.FORCE_MASK] = force
        gains[kernels.FOLLOW_MASK] = modes == FOLLOW
        gains[kernels.LEAD, :3] = VELOCITY_LEAD_M  # rotations: unbounded (0)
        gains[kernels.MAX_ERROR] = np.where(force, np.inf, MAX_ERROR)  # a force axis's lead bounds it
        gains[kernels.SPEED] = speeds
        gains[kernels.ADMITTANCE] = 1.0 / (DEFAULT_STIFFNESS * FORCE_TIME_CONSTANT_S)
        gains[kernels.SEEK_ADMITTANCE] = 1.0 / (DEFAULT_STIFFNESS * SEEK_TIME_CONSTANT_S)
        gains[kernels.FORCE_MARGIN] = FORCE_MARGIN
        gains[kernels.STORE_MARGIN] = STORE_MARGIN + (stiffness * reach if reach is not None else 0.0)
        self._refreshes = 0

    def at_rest(self) -> None:
        """An episode starts: no commanded motion or push carries over from the last one."""
        self.commanded_velocity[:] = 0.0
        self.brake[:] = 0.0
        self.turn[:] = 0.0
        self.spring[:] = 0.0
        self.free[:] = 0.0

    def move_frame(self, frame_r: np.ndarray) -> None:
        """The task frame turned (a `moving` frame): new axes, the same gains and force integrators;
        the next tick refreshes the dynamics."""
        self.frame_r[:] = frame_r
        self.frame_rt[:] = frame_r.T
        self.r6[:3, :3] = frame_r
        self.r6[3:, 3:] = frame_r
        self.age[0] = self.DYNAMICS_PERIOD

    @property
    def needs_dynamics(self) -> bool:
        """Whether the dynamics are due (`refresh` before the next torques)."""
        return self.age[0] >= self.DYNAMICS_PERIOD

    def refresh(self, s: RobotState) -> None:
        """The dynamics terms from a state read with its dynamics; ControlFault if the arm cannot follow
        (a non-finite state, a joint at its limit, a singularity)."""
        fault = kernels.joint_fault(s.q, s.dq, self.lower, self.upper, JOINT_MARGIN)
        if fault == -2:
            raise ControlFault("the robot state is not finite")
        if fault >= 0:
            raise ControlFault(f"joint limit: joint {fault + 1} at {math.degrees(s.q[fault]):.1f} deg (range "
                               f"{math.degrees(self.lower[fault]):.0f} to {math.degrees(self.upper[fault]):.0f} deg)")
        part = s.part_wrench if s.part_wrench is not None else self._no_extra
        self._refreshes += 1
        condition = kernels.dynamics_terms(
            s.jacobian, s.mass, s.bias, s.q, s.dq, self.rest, self.r6, self.stiffness, part, DAMPING_RATIO,
            NULL_STIFFNESS, NULL_DAMPING, self._refreshes % self.SINGULARITY_CHECK_PERIOD == 1,
            self.gains[kernels.DAMPING_RATE], self.jt, self.bias)
        if condition > 1e8:
            raise ControlFault("singularity: the arm cannot move the tool in every direction here")
        self.age[0] = 0
