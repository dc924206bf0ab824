"""The wrist force/torque reading: contact wrench on the held part, as a sensor would report it.

PyBullet's joint force/torque sensor misreads under torque control (it read
189-434 N where the truth was 0.98 N on this build), so the reading is
computed from the contacts on the held part: normal and both friction
forces, shifted to the TCP. Gravity on the part is not a contact, so the
reading is weight-compensated by construction. The sensor adds white noise
and a first-order low-pass filter, like a strain-gauge sensor's electronics.
"""

from __future__ import annotations

import math

import numpy as np

#: sensor noise, standard deviation per axis (N, Nm): a small industrial F/T sensor
FORCE_NOISE_N = 0.05
TORQUE_NOISE_NM = 0.002
#: cut-off of the sensor's low-pass filter (Hz)
FILTER_HZ = 100.0


def contact_wrench(contacts, tcp: np.ndarray, extra_force=None) -> tuple[np.ndarray, float]:
    """Force and torque (world axes, about the TCP) that contacts exert on body A, and the force norm.

    `contacts` are PyBullet contact points with the held part as body A (plain
    float arithmetic: this runs every tick for every contact point).
    """
    tx, ty, tz = float(tcp[0]), float(tcp[1]), float(tcp[2])
    fx = fy = fz = mx = my = mz = 0.0
    items = [(cp[5], cp[9], cp[7], cp[10], cp[11], cp[12], cp[13]) for cp in contacts]
    if extra_force is not None:
        point, f = extra_force
        items.append((point, 1.0, f, 0.0, (0, 0, 0), 0.0, (0, 0, 0)))
    for point, normal, n, f1, d1, f2, d2 in items:
        gx = normal * n[0] - f1 * d1[0] - f2 * d2[0]
        gy = normal * n[1] - f1 * d1[1] - f2 * d2[1]
        gz = normal * n[2] - f1 * d1[2] - f2 * d2[2]
        rx, ry, rz = point[0] - tx, point[1] - ty, point[2] - tz
        fx += gx
        fy += gy
        fz += gz
        mx += ry * gz - rz * gy
        my += rz * gx - rx * gz
        mz += rx * gy - ry * gx
    return np.array((fx, fy, fz, mx, my, mz)), math.sqrt(fx * fx + fy * fy + fz * fz)


class WristSensor:
    """Noise and filtering of the true wrench; `read` returns world-axis force and torque at the TCP."""

    def __init__(self, timestep: float, rng: np.random.Generator):
        self.alpha = timestep / (timestep + 1.0 / (2.0 * math.pi * FILTER_HZ))
        self.sigma = np.array([FORCE_NOISE_N] * 3 + [TORQUE_NOISE_NM] * 3)
        self.reset(rng)

    BLOCK = 1024  # noise is drawn this many ticks at a time

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.value = np.zeros(6)
        self._noise = np.empty((0, 6))
        self._next = 0

    def update(self, true_wrench: np.ndarray) -> np.ndarray:
        if self._next == len(self._noise):
            self._noise = self.sigma * self.rng.standard_normal((self.BLOCK, 6))
            self._next = 0
        noisy = true_wrench + self._noise[self._next]
        self._next += 1
        self.value += self.alpha * (noisy - self.value)
        return self.value
