"""The built-in worlds of docs/worlds.md, by name."""

from __future__ import annotations

from amp_dsl.sim.scenes.gear_shaft import GearShaft
from amp_dsl.sim.scenes.han_modular import HanModular
from amp_dsl.sim.scenes.peg_in_hole import PegInHole
from amp_dsl.sim.scenes.slot_extraction import SlotExtraction
from amp_dsl.sim.scenes.surface import Surface

SCENES = {cls.name: cls for cls in (Surface, PegInHole, HanModular, GearShaft, SlotExtraction)}
