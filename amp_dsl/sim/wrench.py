"""The wrist force/torque reading: contact wrench on the held part, as a sensor would report it.

PyBullet's joint force/torque sensor misreads under torque control (it read
189-434 N where the truth was 0.98 N on this build), so the reading is
computed from the contacts on the held part: normal and both friction
forces (counted on the part whichever body Bullet put first in each pair:
`origin_wrench`), shifted to the TCP. Gravity on the part is not a contact,
so the reading is weight-compensated by construction. The sensor adds white noise
and a first-order low-pass filter, like a strain-gauge sensor's electronics.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: sensor noise, standard deviation per axis (N, Nm): a small industrial F/T sensor
FORCE_NOISE_N = 0.05
TORQUE_NOISE_NM = 0.002
#: cut-off of the sensor's low-pass filter (Hz)
FILTER_HZ = 100.0


def origin_wrench(contacts, extra_force=None) -> tuple[float, ...]:
    """Force and moment about the world origin (world axes) that contacts exert on body A.

    `contacts` are PyBullet contact points with the held part as body A, `extra_force` a (point, force)
    the scene applies besides them (plain float arithmetic: this runs every tick for every contact
    point; `wrench_at` moves the sum to the TCP).
    """
    if extra_force is not None:
        # a force at a point, in the layout of a contact point: the force as its normal, magnitude 1
        point, force = extra_force
        contacts = (*contacts, (0, 0, 0, 0, 0, point, point, force, 0.0, 1.0, 0.0, (0.0,) * 3, 0.0, (0.0,) * 3))
    fx = fy = fz = mx = my = mz = 0.0
    for _, _, _, _, _, (px, py, pz), _, (nx, ny, nz), _, normal, f1, (ax, ay, az), f2, (bx, by, bz) in contacts:
        # The friction forces act on the manifold's first body along its directions, which are
        # `btPlaneSpace1` of its normal; PyBullet turns the normal towards the part but not the directions,
        # so they tell which body was first: the first direction is +-plane_space(normal)'s first.
        first = (az * ny - ay * nz) if nz > 0.7071067811865476 or nz < -0.7071067811865476 else (ay * nx - ax * ny)
        if first < 0.0:
            f1, f2 = -f1, -f2
        gx = normal * nx + f1 * ax + f2 * bx
        gy = normal * ny + f1 * ay + f2 * by
        gz = normal * nz + f1 * az + f2 * bz
        fx += gx
        fy += gy
        fz += gz
        mx += py * gz - pz * gy
        my += pz * gx - px * gz
        mz += px * gy - py * gx
    return fx, fy, fz, mx, my, mz


@njit(cache=True)
def wrench_at(origin, tcp, out) -> float:
    """The wrench `origin` (about the world origin) as force and torque about `tcp`, written to `out`;
    returns the force's norm."""
    fx, fy, fz = origin[0], origin[1], origin[2]
    tx, ty, tz = tcp[0], tcp[1], tcp[2]
    out[0], out[1], out[2] = fx, fy, fz
    out[3] = origin[3] - (ty * fz - tz * fy)
    out[4] = origin[4] - (tz * fx - tx * fz)
    out[5] = origin[5] - (tx * fy - ty * fx)
    return math.sqrt(fx * fx + fy * fy + fz * fz)


@njit(cache=True)
def sensor_filter(true_wrench, noise, alpha, raw, value) -> None:
    """One tick of the sensor: `raw` = truth plus noise, `value` its first-order low-pass (in place)."""
    for i in range(6):
        raw[i] = true_wrench[i] + noise[i]
        value[i] += alpha * (raw[i] - value[i])


#: the sensor in one record (world axes, N and Nm about the TCP): the true wrench it measures, its reading
#: before the filter and after it, and the filter's gain per tick
SENSOR_STATE = np.dtype([("truth", "f8", 6), ("raw", "f8", 6), ("value", "f8", 6), ("alpha", "f8")])


class WristSensor:
    """Noise and filtering of the true wrench `truth`: `value` is the filtered reading (world axes, N
    and Nm about the TCP), `raw` the same before the filter (what a limit monitor sees: it cannot wait
    for the filter); all three are views of the record `state`, which the control loop's compiled
    sensing takes whole. The noise is drawn `BLOCK` ticks at a time: `noise[cursor[0]]` is the next
    tick's, and `refill` is due when the cursor reaches the end."""

    BLOCK = 1024

    def __init__(self, timestep: float, rng: np.random.Generator):
        self.alpha = timestep / (timestep + 1.0 / (2.0 * math.pi * FILTER_HZ))
        self.sigma = np.array([FORCE_NOISE_N] * 3 + [TORQUE_NOISE_NM] * 3)
        self.state = np.zeros(1, SENSOR_STATE)
        self.state["alpha"] = self.alpha
        self.truth, self.raw, self.value = (self.state[name][0] for name in ("truth", "raw", "value"))
        self.noise = np.zeros((self.BLOCK, 6))
        self.cursor = np.zeros(1, dtype=np.int64)
        self.reset(rng)

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.truth[:] = 0.0
        self.value[:] = 0.0
        self.raw[:] = 0.0
        self.cursor[0] = self.BLOCK  # drawn at the first tick, from the episode's generator

    def refill(self) -> None:
        """The next `BLOCK` ticks' noise."""
        self.noise[:] = self.sigma * self.rng.standard_normal((self.BLOCK, 6))
        self.cursor[0] = 0
