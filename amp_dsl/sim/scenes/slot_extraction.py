"""`slot_extraction`: an object seated in a slot of a fixture, grasped (after Serrano-Munoz et al. 2021).

Fixture 0.1 x 0.1 x 0.03 m with a slot 0.1 m long and 10 mm deep through it
along its x, centred; the object (0.1 x 0.02 x 0.04 m) sits in the slot and
slides out along x. The clearance is total: the slot is 20.15 mm wide, the
object its nominal 20 mm. The fixture is a floor box and two rails. The site
`fixture.slot` is the centre of the slot's floor, x along the slot; the
fixture turns by `rotation` about z.
"""

from __future__ import annotations

import math

import numpy as np

from amp_dsl.sim.world import TABLE_TOP_M, WORKPIECE_XY, World
from amp_dsl.transforms import FLIP_X, Pose, rot_z

FIXTURE = (0.1, 0.1, 0.03)
SLOT = (0.1, 0.02, 0.01)
OBJECT = (0.1, 0.02, 0.04)
CLEARANCE_M = 0.00015   # total: slot width minus object width


class SlotExtraction(World):
    name = "slot_extraction"
    target = ("fixture", "slot")
    start_in_target = Pose([0.0, 0.0, 0.0], FLIP_X)  # seated, not above the site
    start_from_truth = True

    def nominal_start(self, believed: dict[str, Pose]) -> Pose:
        """The grasp of the seated object, of the two a parallel gripper can take on a box (turned by
        180 deg about the vertical) the one whose yaw is within 90 deg of the world's x: beyond it the
        last joint starts within a few degrees of its limit (at 175 deg the wrist reached its end
        within 0.6 s of a pull)."""
        start = super().nominal_start(believed)
        if abs(math.atan2(start.r[1, 0], start.r[0, 0])) > math.pi / 2 + 1e-9:
            start = Pose(start.p, rot_z(math.pi) @ start.r)
        return start

    def build(self) -> None:
        p = self.params
        self.make_part([OBJECT[0] / 2, OBJECT[1] / 2, OBJECT[2] / 2], mass=0.2)
        floor_z = FIXTURE[2] - SLOT[2]
        width = SLOT[1] + CLEARANCE_M
        rail_w = (FIXTURE[1] - width) / 2
        pieces = [("box", [FIXTURE[0] / 2, FIXTURE[1] / 2, floor_z / 2], Pose([0, 0, -floor_z / 2], np.eye(3)))]
        for side in (1.0, -1.0):
            pieces.append(("box", [FIXTURE[0] / 2, rail_w / 2, SLOT[2] / 2],
                           Pose([0, side * (width + rail_w) / 2, SLOT[2] / 2], np.eye(3))))
        slot = Pose([WORKPIECE_XY[0], WORKPIECE_XY[1], TABLE_TOP_M + floor_z], rot_z(p["rotation"]))
        bodies = self.physics.pieces(pieces, slot, rgba=(0.5, 0.55, 0.5, 1), friction=p["friction"])
        self.add_object("fixture", slot, bodies, {"slot": Pose.identity()})
