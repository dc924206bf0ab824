"""The per-tick arithmetic of the control law, compiled with numba.

A control tick does a few dozen operations on 3- and 6-vectors; as NumPy
calls each costs about a microsecond of interpreter overhead, more than the
arithmetic. Compiled, the torque law costs a few microseconds. The functions
are plain loops over small arrays, cached on disk after their first
compilation; `control.py` documents the law.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from amp_dsl.transforms import coordinates_kernel, matrix_kernel, rotvec_kernel

#: rows of the `gains` array that `torques` reads (each 6 long, task axes): the stiffness, the damping
#: rate, the axis's kind (1 in exactly one of the four mask rows), how far a moving target may lead the
#: TCP (velocity axes, m or rad), the error saturation, the speed bound (position axes' approach, force
#: axes' free-space speed; m/s or rad/s), the admittance of force axes (m/s per N, rad/s per Nm), the
#: push a force axis may add to its set-point when it cannot reach it (N, Nm), the largest admittance its
#: seek may reach (m/s per N, rad/s per Nm), the push a moving target may store beyond the force read (N, Nm)
(STIFFNESS, DAMPING_RATE, POSITION_MASK, VELOCITY_MASK, FORCE_MASK, LEAD, MAX_ERROR, SPEED, ADMITTANCE,
 FORCE_MARGIN, FOLLOW_MASK, SEEK_ADMITTANCE, STORE_MARGIN) = range(13)
GAIN_ROWS = 13
#: entries of the `approach` array: acceleration of the translation (m/s^2) and of each rotation
#: angle (rad/s^2), and the decelerations that brake the motion a primitive starts in (m/s^2, rad/s^2)
ACCELERATION, ANGULAR_ACCELERATION, STOP_DECELERATION, STOP_ANGULAR_DECELERATION = range(4)


@njit(cache=True)
def _approach_step(distance: float, speed: float, top: float, acceleration: float, dt: float) -> float:
    """How far a target `distance` away is approached in one tick, from `speed`: accelerate up to `top`,
    and brake so as to arrive at rest (a trapezoidal profile)."""
    s = min(top, speed + acceleration * dt, math.sqrt(2.0 * acceleration * distance))
    return min(distance, max(s, acceleration * dt) * dt)


#: a force axis reads no contact while its measured force, along its set-point, stays below this share of
#: it or SEEK_FLOOR, whichever is larger (N on x y z, Nm on a b c: five standard deviations of the filtered
#: reading's noise), and below half the set-point; after SEEK_AFTER_S of that it is in free space and
#: seeks (s)
SEEK_BELOW = 0.1
SEEK_FLOOR_N, SEEK_FLOOR_NM = 0.15, 0.006
SEEK_AFTER_S = 0.03


@njit(cache=True)
def _seek(f_d: float, f_meas: float, top: float, admittance: float, largest: float, free: np.ndarray, i: int,
          dt: float) -> float:
    """The speed a force axis's target adds to its admittance velocity in free space, signed as its
    set-point: what takes the whole set-point across at the axis's speed `top` (at most at `largest`
    times it), once the axis has read no contact for SEEK_AFTER_S (`free[i]`, s, counted here), and nothing
    at once when it reads one. Zero for a set-point that the admittance alone takes across at `top`, and
    for a zero set-point; in contact the admittance alone regulates the force, so the seek leaves the
    force loop's gain as it is."""
    size = abs(f_d)
    along = f_meas if f_d > 0.0 else -f_meas
    if along < min(0.5 * size, max(SEEK_BELOW * size, SEEK_FLOOR_N if i < 3 else SEEK_FLOOR_NM)):
        free[i] += dt
    else:
        free[i] = 0.0
    seek = min(top, size * largest) - size * admittance
    if seek <= 0.0 or free[i] < SEEK_AFTER_S - 1e-9:
        return 0.0
    return math.copysign(seek, f_d)


@njit(cache=True)
def _wrap(angle: float) -> float:
    """Into [-pi, pi)."""
    return angle - 2.0 * math.pi * math.floor((angle + math.pi) / (2.0 * math.pi))


@njit(cache=True)
def _mm(a, b):
    """The matrix product a b in plain loops: for the arm's small matrices BLAS costs more than the sums."""
    n, k, m = a.shape[0], a.shape[1], b.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            total = 0.0
            for p in range(k):
                total += a[i, p] * b[p, j]
            out[i, j] = total
    return out


@njit(cache=True)
def approach(x_d, x_c, v_c, a_c, position_mask, speed, limits, dt) -> None:
    """Move the commanded pose `x_c` of the position axes towards their targets `x_d` along a bounded
    path, and set their velocity `v_c` and acceleration `a_c` (other axes are left alone): the
    translation as one vector (its speed is the TCP's) at most at the speed v whose components keep
    sum (v_i / speed_i)^2 <= 1 (each axis's `speed` when it moves alone, the common one when the
    speeds are equal: an axis that does not move does not slow the others), each rotation angle on
    its own at most at its `speed`, taking the short way round."""
    d = np.zeros(3)
    now = 0.0
    for i in range(3):
        if position_mask[i]:
            d[i] = x_d[i] - x_c[i]
            now += v_c[i] * v_c[i]
    distance = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    top, slowest, fastest, share = math.inf, math.inf, 0.0, 0.0
    for i in range(3):
        if position_mask[i] and d[i] != 0.0:
            slowest, fastest = min(slowest, speed[i]), max(fastest, speed[i])
            share += (d[i] / distance / speed[i]) ** 2  # sum of (u_i / speed_i)^2, u the direction
    if slowest == fastest:  # one speed (the usual case): exactly it, as the TCP's
        top = slowest
    elif share > 0.0:
        top = 1.0 / math.sqrt(share)
    step = _approach_step(distance, math.sqrt(now), top, limits[ACCELERATION], dt) if distance > 0.0 else 0.0
    for i in range(3):
        if position_mask[i]:
            move = d[i] * step / distance if distance > 0.0 else 0.0
            x_c[i] += move
            a_c[i] = (move / dt - v_c[i]) / dt
            v_c[i] = move / dt
    for i in range(3, 6):
        if position_mask[i]:
            togo = _wrap(x_d[i] - x_c[i])
            step = _approach_step(abs(togo), abs(v_c[i]), speed[i], limits[ANGULAR_ACCELERATION], dt)
            move = step if togo > 0.0 else -step
            x_c[i] = _wrap(x_c[i] + move)
            a_c[i] = (move / dt - v_c[i]) / dt
            v_c[i] = move / dt


@njit(cache=True)
def _braked(brake, limits, angles, dt, shift, change) -> None:
    """One tick of braking the translation `brake[:3]` (m/s) and the turn `brake[3:]` (angular velocity,
    rad/s, task axes) in place at the stop decelerations of `limits`: how far the targets move meanwhile
    (`shift`: m, and rad of the angles a b c at `angles`, the TCP's) and the rate of change fed forward
    (`change`: m/s^2, rad/s^2 of the angles)."""
    for first, deceleration in ((0, limits[STOP_DECELERATION]), (3, limits[STOP_ANGULAR_DECELERATION])):
        size = math.sqrt(brake[first] ** 2 + brake[first + 1] ** 2 + brake[first + 2] ** 2)
        if size == 0.0:
            continue
        scale = max(0.0, size - deceleration * dt) / size
        for i in range(first, first + 3):
            after = brake[i] * scale
            shift[i] = 0.5 * (brake[i] + after) * dt
            change[i] = (after - brake[i]) / dt
            brake[i] = after
    _angle_rates(shift, angles)
    _angle_rates(change, angles)


@njit(cache=True)
def _angle_rates(v, angles) -> None:
    """An angular quantity `v[3:]` (task axes) as the rates of the angles a b c at `angles` it makes, in
    place: the inverse of `_angular_target`'s map (none at gimbal lock, b = +-90 deg)."""
    b, c = angles[4], angles[5]
    sb, cb, sc, cc = math.sin(b), math.cos(b), math.sin(c), math.cos(c)
    if abs(cb) < 1e-6:
        return
    w0, w1, w2 = v[3], v[4], v[5]
    v[3] = (cc * w0 + sc * w1) / cb
    v[4] = -sc * w0 + cc * w1
    v[5] = w2 + sb * v[3]


@njit(cache=True)
def angle_torques(torque, angles, out) -> None:
    """A torque about the task axes (`torque[3:]`, Nm) as the torques about the axes the angles a b c at
    `angles` turn (`out[3:]`, which may be `torque`), the transpose of `_angular_target`'s map: what a
    force axis on an angle regulates, so that the turn it admits is the one its torque drives (the task
    axes themselves while b and c are 0). For R = Rz(c) Ry(b) Rx(a), a turns about Rz Ry e_x, b about
    Rz e_y, c about e_z."""
    b, c = angles[4], angles[5]
    sb, cb, sc, cc = math.sin(b), math.cos(b), math.sin(c), math.cos(c)
    tx, ty, tz = torque[3], torque[4], torque[5]
    out[3] = cc * cb * tx + sc * cb * ty - sb * tz
    out[4] = -sc * tx + cc * ty
    out[5] = tz


@njit(cache=True)
def _angular_target(target, target_v, target_a) -> None:
    """The rotation target's rates of change of its angles a b c (`target_v[3:]`, `target_a[3:]`) as the
    angular velocity and acceleration they make, in place: the damping compares them with the TCP's
    angular velocity, and the two agree only while one angle changes alone. For R = Rz(c) Ry(b) Rx(a),
    w = a' Rz Ry e_x + b' Rz e_y + c' e_z, and its derivative."""
    b, c = target[4], target[5]
    da, db, dc = target_v[3], target_v[4], target_v[5]
    aa, ab, ac = target_a[3], target_a[4], target_a[5]
    sb, cb, sc, cc = math.sin(b), math.cos(b), math.sin(c), math.cos(c)
    target_v[3] = cc * cb * da - sc * db
    target_v[4] = sc * cb * da + cc * db
    target_v[5] = -sb * da + dc
    target_a[3] = cc * cb * aa - sc * ab - sc * cb * da * dc - cc * sb * da * db - cc * db * dc
    target_a[4] = sc * cb * aa + cc * ab + cc * cb * da * dc - sc * sb * da * db - sc * db * dc
    target_a[5] = -sb * aa - cb * da * db + ac


@njit(cache=True)
def torques(x, twist, x_d, v_d, a_d, f_d, f_meas, extra, tcp_r, frame_r, angle_ref, gains, approach_limits, x_c,
            v_c, brake, turn, free, jt, bias, dt, tau, spring) -> None:
    """Joint torques `tau` of the hybrid law for one tick (`control.py` gives the law), updating in place
    the commanded pose `x_c` and velocity `v_c` of the position axes (`approach`), the moving targets
    `x_d` of velocity and force axes (`v_d`, `a_d`: a followed path's velocity and acceleration), and the
    motion being braked (`brake`: the translation and the turn, on the axes `HybridController.begin` brakes):
    while it lasts, the targets of those axes carry it on as it slows down. `turn` gets the angular velocity
    the rotation targets make (task axes, rad/s), and `spring` the stiffness term K (x_t - x) applied (task
    axes, N and Nm): what a next primitive's force axes take over. `free` counts how long each force axis
    has read no contact (s; `_seek`).

    `gains` rows are indexed by the constants above; `jt` is the 7x12 matrix [J^T R Lambda | J^T R] mapping
    task-space accelerations (damping) and task wrenches to joint torques; `bias` the gravity, Coriolis,
    posture and held-part torques.
    """
    a_c = np.zeros(6)
    approach(x_d, x_c, v_c, a_c, gains[POSITION_MASK], gains[SPEED], approach_limits, dt)
    shift, change = np.zeros(6), np.zeros(6)
    for i in range(3):  # a velocity axis takes over the braked motion its set-point continues (no dip between
        if gains[VELOCITY_MASK, i] and brake[i] * (v_d[i] - v_c[i]) > 0.0:  # two primitives moving alike)
            taken = math.copysign(min(abs(brake[i]), abs(v_d[i] - v_c[i])), brake[i])
            v_c[i], brake[i] = v_c[i] + taken, brake[i] - taken
    if brake.any():  # no temporary array on the tick's path
        _braked(brake, approach_limits, x, dt, shift, change)
    target = np.empty(6)      # the pose the spring pulls towards, the velocity the damping tracks, and the
    target_v = np.empty(6)    # acceleration fed forward (the approach's, through the task-space inertia)
    target_a = np.zeros(6)
    for i in range(6):
        if gains[POSITION_MASK, i]:
            x_c[i] += shift[i]
            target[i] = x_c[i]
            target_v[i] = v_c[i] + shift[i] / dt
            target_a[i] = a_c[i] + change[i]
            continue
        if gains[FOLLOW_MASK, i]:
            # a followed trajectory: its pose, its velocity and its acceleration (feed-forward) are the target,
            # as they come
            target[i] = x_d[i]
            target_v[i] = v_d[i]
            target_a[i] = a_d[i]
            v_c[i] = v_d[i]  # the commanded motion a next primitive brakes
            continue
        # a moving target stores no more push than is read (or fed forward) plus a margin: what a latch lets go
        stored = (abs(f_meas[i]) + abs(extra[i]) + gains[STORE_MARGIN, i]) / gains[STIFFNESS, i]
        if gains[VELOCITY_MASK, i]:
            wanted = v_d[i]
            lead = min(gains[LEAD, i], stored) if gains[LEAD, i] > 0.0 else 0.0
        else:
            # a force axis: its target moves against the force error (admittance), at most at its free-space speed
            top = gains[SPEED, i]
            seek = _seek(f_d[i], f_meas[i], top, gains[ADMITTANCE, i], gains[SEEK_ADMITTANCE, i], free, i, dt)
            wanted = min(max(-gains[ADMITTANCE, i] * (f_d[i] - f_meas[i]) - seek, -top), top)
            lead = min((abs(f_d[i]) + gains[FORCE_MARGIN, i]) / gains[STIFFNESS, i], stored)
        # the target's velocity changes at most at the approach's acceleration, fed forward while it ramps and on
        # a velocity axis whose target moves (not held at its lead); a force axis's smaller changes follow noise
        step = approach_limits[ACCELERATION if i < 3 else ANGULAR_ACCELERATION] * dt
        v = min(max(wanted, v_c[i] - step), v_c[i] + step)
        moved = x_d[i] + v * dt + shift[i]
        x_d[i] = min(max(moved, x[i] - lead), x[i] + lead) if lead > 0.0 else moved
        if v != wanted or (gains[VELOCITY_MASK, i] and x_d[i] == moved):
            target_a[i] = (v - v_c[i]) / dt
        v_c[i] = v
        target[i] = x_d[i]
        target_v[i] = v + shift[i] / dt
        target_a[i] += change[i]
    _angular_target(target, target_v, target_a)
    turn[:] = target_v[3:]  # the angular velocity commanded: what a next primitive brakes
    error = np.empty(6)
    for i in range(3):
        error[i] = target[i] - x[i]
    # the rotation still to go, r_des tcp_r^T in world axes, with r_des = frame_r Rabc(target) angle_ref
    rabc = np.empty((3, 3))
    matrix_kernel(target[3], target[4], target[5], rabc)
    relative = _mm(_mm(_mm(frame_r, rabc), angle_ref), tcp_r.T)
    world = np.empty(3)
    rotvec_kernel(relative, world)
    for i in range(3):
        error[3 + i] = frame_r[0, i] * world[0] + frame_r[1, i] * world[1] + frame_r[2, i] * world[2]
    inputs = np.empty(12)
    for i in range(6):
        limit = gains[MAX_ERROR, i]
        e = min(max(error[i], -limit), limit)
        inputs[i] = gains[DAMPING_RATE, i] * (target_v[i] - twist[i]) + target_a[i]
        spring[i] = gains[STIFFNESS, i] * e
        inputs[6 + i] = spring[i] - extra[i]
    for j in range(7):
        total = bias[j]
        for k in range(12):
            total += jt[j, k] * inputs[k]
        tau[j] = total


@njit(cache=True)
def _spd_inverse(a):
    """The inverse of a symmetric positive definite matrix (the arm's mass matrix, J M^-1 J^T) through
    its Cholesky factor L, in plain loops: inv(a) = L^-T L^-1. A matrix that is not positive definite
    (a singular pose) gives NaN or inf entries, which the caller's checks catch."""
    n = a.shape[0]
    low = np.zeros((n, n))
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d -= low[j, k] * low[j, k]
        low[j, j] = math.sqrt(d) if d > 0.0 else math.nan
        for i in range(j + 1, n):
            v = a[i, j]
            for k in range(j):
                v -= low[i, k] * low[j, k]
            low[i, j] = v / low[j, j]
    inv_low = np.zeros((n, n))  # L^-1, lower triangular, by forward substitution
    for j in range(n):
        inv_low[j, j] = 1.0 / low[j, j]
        for i in range(j + 1, n):
            v = 0.0
            for k in range(j, i):
                v -= low[i, k] * inv_low[k, j]
            inv_low[i, j] = v / low[i, i]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            v = 0.0
            for k in range(j, n):
                v += inv_low[k, i] * inv_low[k, j]
            out[i, j] = v
            out[j, i] = v
    return out


@njit(cache=True)
def joint_fault(q, dq, lower, upper, margin) -> int:
    """-2 if the joint state is not finite, the first joint within `margin` (rad) of its limits, or -1."""
    for j in range(q.shape[0]):
        if not (math.isfinite(q[j]) and math.isfinite(dq[j])):
            return -2
    for j in range(q.shape[0]):
        if q[j] < lower[j] + margin or q[j] > upper[j] - margin:
            return j
    return -1


@njit(cache=True)
def dynamics_terms(jac, mass, bias, q, dq, rest, r6, stiffness, part_wrench, damping_ratio, null_stiffness,
                   null_damping, with_condition, rates, jt, total) -> float:
    """The slowly varying terms of the law from the joint-space dynamics, written in place: the damping
    rates per task axis (`rates`, 6), the 7x12 torque map `jt` and the bias torques `total` (7); returns
    the condition number of J M^-1 J^T if `with_condition` (an eigenvalue problem), else 0.

    Damping rates are `damping_ratio` of critical for the stiffness through the task-space inertia L; the
    bias is gravity and Coriolis, the posture control in the dynamically consistent null space, and the
    torques that carry the held part.
    """
    m_inv = _spd_inverse(mass)
    jac_t = jac.T.copy()
    inv_lambda = _mm(_mm(jac, m_inv), jac_t)
    lam_world = _spd_inverse(inv_lambda)
    r6t = r6.T.copy()
    lam = _mm(_mm(r6t, lam_world), r6)
    for i in range(6):
        rates[i] = 2.0 * damping_ratio * math.sqrt(stiffness[i] / lam[i, i])
    jt[:, :6] = _mm(jac_t, _mm(r6, lam))
    jt[:, 6:] = _mm(jac_t, r6)
    jbar = _mm(_mm(m_inv, jac_t), lam_world)
    null = _mm(np.eye(7) - _mm(jac_t, jbar.T.copy()), mass)
    posture = null_stiffness * (rest - q) - null_damping * dq
    for j in range(7):
        v = bias[j]
        for k in range(7):
            v += null[j, k] * posture[k]
        for k in range(6):
            v += jac_t[j, k] * part_wrench[k]
        total[j] = v
    if not with_condition:
        return 0.0
    for i in range(6):
        for k in range(6):
            if not math.isfinite(inv_lambda[i, k]):
                return math.inf
    eigenvalues = np.linalg.eigvalsh(inv_lambda)
    return eigenvalues[-1] / eigenvalues[0] if eigenvalues[0] > 0.0 else math.inf


@njit(cache=True)
def task_signals(tcp_p, tcp_r, task_p, task_r, angle_ref, wrench, twist, world_force, world_twist, task_force,
                 task_velocity, task_pose):
    """The measured wrench and the twist in world and task axes and the TCP's coordinates in the task
    frame (`transforms.coordinates_kernel`), written in place; the task wrench's torques are those about
    the axes the TCP's angles turn (`angle_torques`: `torque.a`, what a torque set-point on `a` regulates)."""
    for i in range(6):
        world_force[i] = wrench[i]
        world_twist[i] = twist[i]
    for block in (0, 3):
        for i in range(3):
            f = 0.0
            v = 0.0
            for j in range(3):
                f += task_r[j, i] * wrench[block + j]
                v += task_r[j, i] * twist[block + j]
            task_force[block + i] = f
            task_velocity[block + i] = v
    coordinates_kernel(tcp_p, tcp_r, task_p, task_r, angle_ref, task_pose)
    angle_torques(task_force, task_pose, task_force)
