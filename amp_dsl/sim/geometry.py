"""Convex pieces for tight-clearance contact: chamfered walls as single hulls, n-gon prisms.

A chamfer built from several boxes leaves seams that snag a peg, so each
chamfered wall is one convex hull (a pentagon-section prism). Hulls are
shrunk by the collision margin so that the margin's rounded shell lands on
the nominal faces (measured in the project's PyBullet notes).
"""

from __future__ import annotations

import math

import numpy as np

from amp_dsl.sim.physics import HULL_MARGIN_M


def offset_convex_polygon(points: np.ndarray, distance: float) -> np.ndarray:
    """Move every edge of a counter-clockwise convex polygon outward by `distance` (inward if negative)."""
    n = len(points)
    lines = []
    for i in range(n):
        a, b = points[i], points[(i + 1) % n]
        d = (b - a) / np.linalg.norm(b - a)
        normal = np.array([d[1], -d[0]])  # outward for counter-clockwise order
        lines.append((a + normal * distance, d))
    out = []
    for i in range(n):
        (p1, d1), (p2, d2) = lines[i - 1], lines[i]
        cross = d1[0] * d2[1] - d1[1] * d2[0]
        t = ((p2[0] - p1[0]) * d2[1] - (p2[1] - p1[1]) * d2[0]) / cross
        out.append(p1 + t * d1)
    return np.array(out)


def prism(section: np.ndarray, length: float, shrink: float = HULL_MARGIN_M) -> np.ndarray:
    """Vertices of a prism: `section` (counter-clockwise, in the y-z plane) extruded along x, centred."""
    inner = offset_convex_polygon(section, -shrink)
    half = length / 2 - shrink
    return np.array([[x, y, z] for x in (-half, half) for y, z in inner])


def chamfered_wall(thickness: float, height: float, chamfer: float, length: float) -> np.ndarray:
    """A wall whose inner face is at y = 0 (wall towards +y), top at z = 0, with a 45 deg chamfer
    of `chamfer` on the inner top edge; extruded along x over `length`."""
    c = min(chamfer, thickness * 0.9, height * 0.9)
    section = np.array([[0.0, -height], [thickness, -height], [thickness, 0.0], [c, 0.0], [0.0, -c]])
    return prism(section, length)


def regular_prism(radius: float, height: float, sides: int, shrink: float = HULL_MARGIN_M) -> np.ndarray:
    """An n-gon prism along z (top at z = 0) whose faces are tangent to a circle of `radius`."""
    outer = radius / math.cos(math.pi / sides) - shrink / math.cos(math.pi / sides)
    ring = [(outer * math.cos(2 * math.pi * (i + 0.5) / sides), outer * math.sin(2 * math.pi * (i + 0.5) / sides))
            for i in range(sides)]
    return np.array([[x, y, z] for z in (-height + shrink, -shrink) for x, y in ring])
