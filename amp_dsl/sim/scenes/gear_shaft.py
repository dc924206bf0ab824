"""`gear_shaft`: a gear with a bore held above a keyed shaft on a movable base (after OEC-IRRL).

The shaft is a 48-gon hull (faces 8 mm from the axis, 25 mm tall, margin
0.02 mm) on an 80 x 80 x 10 mm base box; with `key`, a key box 4 mm wide
stands 2 mm proud of the shaft along the base's +x. The gear (radius 25 mm,
15 mm thick) is a ring of 48 box segments whose inner faces lie
`8 mm + clearance / 2` from the axis, parallel to the shaft's faces; with
`key`, the 7 segments that would cover the keyway (0.55 mm wider than the
key, 0.5 mm deeper) give way to two side walls and a floor, 44 boxes in all,
and the gear may turn about 0.03 rad either way (0.275 mm of play at the
key's 10 mm tip). The boxes are one rigid body, one URDF link
(`Physics.rigid_boxes` says why not a compound shape or a multibody).
"""

from __future__ import annotations

import math

import numpy as np

from amp_dsl.sim.geometry import regular_prism
from amp_dsl.sim.world import PART_FRICTION, TABLE_TOP_M, WORKPIECE_XY, HeldPart, World
from amp_dsl.transforms import Pose, rot_z

SHAFT_R_M, SHAFT_H_M = 0.008, 0.025
BASE = (0.08, 0.08, 0.01)
GEAR_R_M, GEAR_T_M, GEAR_MASS_KG = 0.025, 0.015, 0.15
SEGMENTS = 48
KEY_W_M, KEY_DEPTH_M = 0.004, 0.002
#: the shaft's margin rounds its top edge by as much: at the default 0.2 mm a gear 0.2 mm off slid on
#: (measured); at 0.02 mm it catches, and a gear pressed sideways with 3 N still slides down the shaft
SHAFT_MARGIN_M = 2e-5
KEY_EMBED_M = 0.0005        # the key box reaches this far into the shaft, so no seam shows between them
KEYWAY_EXTRA_W_M = 0.00055  # keyway width minus key width
KEYWAY_EXTRA_D_M = 0.0005   # keyway floor beyond the key's tip


def gear_boxes(bore: float, keyed: bool) -> list[tuple[list[float], Pose]]:
    """The gear around a bore of radius `bore` (m) as boxes (half extents, pose in the gear's frame;
    m): z along the bore, the gear's centre at the origin, the keyway (if any) along +x."""
    half_w = GEAR_R_M * math.tan(math.pi / SEGMENTS)   # wide enough to close the ring at the rim
    radial = GEAR_R_M - bore
    half_t = GEAR_T_M / 2
    keyway = (KEY_W_M + KEYWAY_EXTRA_W_M) / 2           # half width
    # a segment stays if its corner nearest the keyway is clear of it (|y| >= keyway)
    angles = [2 * math.pi * i / SEGMENTS for i in range(SEGMENTS)]
    kept = [a for a in angles
            if not keyed or math.cos(a) <= 0 or bore * abs(math.sin(a)) - half_w * math.cos(a) >= keyway]
    boxes = [([radial / 2, half_w, half_t], Pose(rot_z(a) @ [bore + radial / 2, 0.0, 0.0], rot_z(a))) for a in kept]
    if keyed:
        first = min(a for a in kept if a > 0)
        # side walls: from where the bore meets the keyway out to the first kept segment's outer corner,
        # so no gap opens between them
        inner = math.sqrt(bore ** 2 - keyway ** 2)
        outer_x = GEAR_R_M * math.cos(first) + half_w * math.sin(first)
        outer_y = GEAR_R_M * math.sin(first) - half_w * math.cos(first)
        wall = [(outer_x - inner) / 2, (outer_y - keyway) / 2, half_t]
        for sign in (1.0, -1.0):
            boxes.append((wall, Pose([(inner + outer_x) / 2, sign * (keyway + outer_y) / 2, 0.0], np.eye(3))))
        floor = SHAFT_R_M + KEY_DEPTH_M + KEYWAY_EXTRA_D_M
        floor_end = math.sqrt(GEAR_R_M ** 2 - keyway ** 2)
        boxes.append(([(floor_end - floor) / 2, keyway + 0.001, half_t],
                      Pose([(floor + floor_end) / 2, 0.0, 0.0], np.eye(3))))
    return boxes


def gear_inertia(bore: float) -> tuple[float, float, float]:
    """Principal inertia (kg m^2) of a disc of radius `GEAR_R_M` with a bore of radius `bore` (m)."""
    r2 = GEAR_R_M ** 2 + bore ** 2
    across = GEAR_MASS_KG * (3 * r2 + GEAR_T_M ** 2) / 12
    return across, across, GEAR_MASS_KG * r2 / 2


class GearShaft(World):
    name = "gear_shaft"
    target = ("gear_base", "shaft")

    def build(self) -> None:
        p = self.params
        keyed = bool(p["key"])
        bore = SHAFT_R_M + p["clearance"] / 2
        gear = self.physics.rigid_boxes(gear_boxes(bore, keyed), Pose([0, 0, 1.0], np.eye(3)), GEAR_MASS_KG,
                                        gear_inertia(bore), rgba=(0.8, 0.65, 0.2, 1), friction=PART_FRICTION)
        self.set_part(HeldPart(gear, GEAR_T_M, GEAR_MASS_KG))
        base_frame = Pose([WORKPIECE_XY[0], WORKPIECE_XY[1], TABLE_TOP_M + BASE[2]], np.eye(3))
        pieces = [("box", [BASE[0] / 2, BASE[1] / 2, BASE[2] / 2], Pose([0, 0, -BASE[2] / 2], np.eye(3)))]
        if keyed:
            length = KEY_DEPTH_M + KEY_EMBED_M
            pieces.append(("box", [length / 2, KEY_W_M / 2, SHAFT_H_M / 2],
                           Pose([SHAFT_R_M + KEY_DEPTH_M - length / 2, 0, SHAFT_H_M / 2], np.eye(3))))
        colour = (0.45, 0.45, 0.5, 1)
        bodies = self.physics.pieces(pieces, base_frame, rgba=colour, friction=0.3)
        top = Pose([0, 0, SHAFT_H_M], np.eye(3))
        shaft = self.physics.hull(regular_prism(SHAFT_R_M, SHAFT_H_M, SEGMENTS, shrink=SHAFT_MARGIN_M),
                                  base_frame.compose(top), rgba=colour, friction=0.3, margin=SHAFT_MARGIN_M)
        bodies.append((shaft, top))
        self.add_object("gear_base", base_frame, bodies,
                        {"shaft": Pose([0, 0, SHAFT_H_M], np.eye(3)), "seat": Pose.identity()})
