"""`gear_shaft`: a gear with a bore held above a shaft on a movable base (after OEC-IRRL).

The shaft is a 48-gon hull (radius 8 mm, 25 mm tall) on an 80 x 80 x 10 mm
base; the gear (radius 25 mm, 15 mm thick) is a ring of 48 boxes whose inner
faces leave `clearance` (total) around the shaft. With `key`, the shaft
carries a 4 mm key and the bore a keyway 0.55 mm wider, so the gear's
rotation about z must match within about 0.03 rad.
"""

from __future__ import annotations

import math

import numpy as np

from amp_dsl.sim.geometry import regular_prism
from amp_dsl.sim.world import TABLE_TOP_M, WORKPIECE_XY, HeldPart, World
from amp_dsl.transforms import Pose, rot_z

SHAFT_R_M, SHAFT_H_M = 0.008, 0.025
BASE = (0.08, 0.08, 0.01)
GEAR_R_M, GEAR_T_M = 0.025, 0.015
SEGMENTS = 48
KEY_W_M, KEY_DEPTH_M = 0.004, 0.002
KEYWAY_EXTRA_M = 0.00055


class GearShaft(World):
    name = "gear_shaft"
    target = ("gear_base", "shaft")

    def build(self) -> None:
        p = self.params
        keyed = bool(p["key"])
        bore = SHAFT_R_M + p["clearance"] / 2
        self._make_gear(bore, keyed)
        base_frame = Pose([WORKPIECE_XY[0], WORKPIECE_XY[1], TABLE_TOP_M + BASE[2]], np.eye(3))
        pieces = [("box", [BASE[0] / 2, BASE[1] / 2, BASE[2] / 2], Pose([0, 0, -BASE[2] / 2], np.eye(3))),
                  ("hull", regular_prism(SHAFT_R_M, SHAFT_H_M, SEGMENTS), Pose([0, 0, SHAFT_H_M], np.eye(3)))]
        if keyed:
            pieces.append(("box", [KEY_DEPTH_M / 2, KEY_W_M / 2, SHAFT_H_M / 2],
                           Pose([SHAFT_R_M + KEY_DEPTH_M / 2 - 0.0002, 0, SHAFT_H_M / 2], np.eye(3))))
        bodies = self.physics.pieces(pieces, base_frame, rgba=(0.45, 0.45, 0.5, 1), friction=0.3)
        self.add_object("gear_base", base_frame, bodies,
                        {"shaft": Pose([0, 0, SHAFT_H_M], np.eye(3)), "seat": Pose.identity()})

    def _make_gear(self, bore: float, keyed: bool) -> None:
        width = 2 * GEAR_R_M * math.tan(math.pi / SEGMENTS)
        radial = GEAR_R_M - bore
        keyway_half = (KEY_W_M + KEYWAY_EXTRA_M) / 2
        pieces = []
        for i in range(SEGMENTS):
            angle = 2 * math.pi * i / SEGMENTS
            if keyed and abs(math.remainder(angle, 2 * math.pi)) * bore < keyway_half + width / 2:
                continue
            centre = rot_z(angle) @ np.array([bore + radial / 2, 0.0, 0.0])
            pieces.append(("box", [radial / 2, width / 2, GEAR_T_M / 2], Pose(centre, rot_z(angle))))
        if keyed:
            deep = bore + KEY_DEPTH_M + 0.0005
            outer = (GEAR_R_M - deep)
            pieces.append(("box", [outer / 2, keyway_half + width, GEAR_T_M / 2],
                           Pose([deep + outer / 2, 0, 0], np.eye(3))))
            side = deep - bore + 0.002
            for sign in (1, -1):
                pieces.append(("box", [side / 2, width, GEAR_T_M / 2],
                               Pose([bore - 0.001 + side / 2, sign * (keyway_half + width), 0], np.eye(3))))
        body = self.physics.box_array([(half, local) for _, half, local in pieces], Pose([0, 0, 1.0], np.eye(3)),
                                      mass=0.15, rgba=(0.8, 0.65, 0.2, 1), friction=0.3)
        self.set_part(HeldPart(body, GEAR_T_M, 0.15))
