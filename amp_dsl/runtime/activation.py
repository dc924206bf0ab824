"""One primitive while it runs (`Activation`): what the episode's tick reads and writes for it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from amp_dsl.runtime import tick
from amp_dsl.runtime.expressions import Signals
from amp_dsl.runtime.policy import Policy
from amp_dsl.runtime.program import CompiledPrimitive, CompiledSkill
from amp_dsl.runtime.setpoints import Setpoints
from amp_dsl.transforms import Pose


@dataclass
class Activation:
    """One primitive while it runs: its own signals and windows, set-points, task frame and policy."""

    name: str                       # qualified: `call.primitive` inside a used skill
    skill: CompiledSkill
    primitive: CompiledPrimitive
    signals: Signals
    setpoints: Setpoints
    task: Pose
    angle_ref: np.ndarray
    moving: bool
    policy: Optional[Policy]
    sensing: tuple = ()       # the arrays `tick.sense` and `tick.command` read and write for it
    commanding: tuple = ()
    sense: Callable = tick.sense  # the two, bound to the types of these arrays (`tick.entry`)
    command: Callable = tick.command
    tick: int = 0
    compiled_stops: bool = False  # whether `sense` evaluates the stop conditions (`conditions`)

    def observation(self) -> np.ndarray:
        return np.array([f(self.signals) for f in self.primitive.learning.observe], dtype=float)
