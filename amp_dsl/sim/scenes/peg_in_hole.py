"""`peg_in_hole`: a square peg held above a block with a square hole (walls of boxes or chamfered hulls)."""

from __future__ import annotations

import numpy as np

from amp_dsl.sim.scenes.walls import hole_walls
from amp_dsl.sim.world import TABLE_TOP_M, WORKPIECE_XY, World
from amp_dsl.transforms import Pose

WALL_M = 0.02
PEG_LENGTH_M = 0.06


class PegInHole(World):
    name = "peg_in_hole"
    target = ("block", "hole")

    def build(self) -> None:
        p = self.params
        peg, clearance, depth = p["peg"], p["clearance"], p["depth"]
        self.make_part([peg / 2, peg / 2, PEG_LENGTH_M / 2])
        hole = peg + clearance
        height = depth + 0.01  # the block stands on the table; its floor is 10 mm thick
        rim = Pose([WORKPIECE_XY[0], WORKPIECE_XY[1], TABLE_TOP_M + height], np.eye(3))
        bodies = self.physics.pieces(hole_walls(hole, hole, depth, p["chamfer"], WALL_M), rim,
                                     rgba=(0.45, 0.5, 0.6, 1), friction=p["friction"])
        self.add_object("block", rim, bodies,
                        {"hole": Pose.identity(), "bottom": Pose([0.0, 0.0, -depth], np.eye(3))})
