"""The contact wrench: normal and friction forces of every contact point, and moments about the TCP."""

from __future__ import annotations

import math

import numpy as np

from amp_dsl.sim.wrench import origin_wrench, wrench_at


def contact(point, normal_dir, normal, f1, d1, f2, d2):
    """A PyBullet contact point tuple with the fields the wrench reads."""
    return (0, 1, 2, -1, -1, tuple(point), tuple(point), tuple(normal_dir), 0.0, normal, f1, tuple(d1), f2, tuple(d2))


def plane_space(n):
    """Bullet's `btPlaneSpace1`: the two friction directions it takes for a contact normal `n`."""
    if abs(n[2]) > math.sqrt(0.5):
        k = 1.0 / math.hypot(n[1], n[2])
        p = np.array([0.0, -n[2] * k, n[1] * k])
        return p, np.array([(n[1] ** 2 + n[2] ** 2) * k, -n[0] * p[2], n[0] * p[1]])
    k = 1.0 / math.hypot(n[0], n[1])
    p = np.array([-n[1] * k, n[0] * k, 0.0])
    return p, np.array([-n[2] * p[1], n[2] * p[0], (n[0] ** 2 + n[1] ** 2) * k])


def test_contacts_and_an_applied_force_sum_to_the_wrench_about_the_tcp():
    rng = np.random.default_rng(4)
    tcp = np.array([0.6, 0.0, 0.25])
    points, forces, contacts = [], [], []
    for k in range(8):
        p, n = rng.normal(size=(2, 3))
        p = tcp + 0.01 * p
        n = n / np.linalg.norm(n)
        if k < 2:  # a table's or a wall's normal: the other branch of the plane space
            n = np.array([0.0, 0.0, 1.0]) if k == 0 else np.array([0.6, -0.8, 0.0])
        fn, f1, f2 = rng.uniform(-5, 5, 3)
        d1, d2 = plane_space(n)
        # Bullet's friction acts on the manifold's first body along the plane space of the manifold's normal;
        # PyBullet turns the normal towards the part (A) but leaves the directions: where the part came
        # second, its normal was -n, and the first direction is -d1
        first = k % 2 == 0
        if not first:
            d1 = -d1
        contacts.append(contact(p, n, abs(fn), f1, d1, f2, d2))
        points.append(p)
        friction = f1 * d1 + f2 * d2
        forces.append(abs(fn) * n + (friction if first else -friction))
    extra_point, extra_force = tcp + np.array([0.0, 0.0, -0.02]), np.array([0.0, 0.0, 3.0])
    points.append(extra_point)
    forces.append(extra_force)
    wrench = np.empty(6)
    norm = wrench_at(origin_wrench(contacts, (tuple(extra_point), tuple(extra_force))), tcp, wrench)
    force = np.sum(forces, axis=0)
    moment = np.sum([np.cross(p - tcp, f) for p, f in zip(points, forces)], axis=0)
    np.testing.assert_allclose(wrench[:3], force, atol=1e-12)
    np.testing.assert_allclose(wrench[3:], moment, atol=1e-12)
    assert abs(norm - np.linalg.norm(force)) < 1e-12
