"""`surface`: a flat rigid table; the held part is a 30 x 30 x 40 mm block."""

from __future__ import annotations

import numpy as np

from amp_dsl.sim.world import TABLE_TOP_M, WORKPIECE_XY, World
from amp_dsl.transforms import Pose


class Surface(World):
    name = "surface"
    target = ("table", "top")

    def build(self) -> None:
        self.make_part([0.015, 0.015, 0.02])
        frame = Pose([WORKPIECE_XY[0], WORKPIECE_XY[1], TABLE_TOP_M], np.eye(3))
        self.add_object("table", frame, [(self.table, Pose([0, 0, -TABLE_TOP_M / 2], np.eye(3)))],
                        {"top": Pose.identity()})
