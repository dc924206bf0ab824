"""Learning adaptive primitives: each one as a Gymnasium environment.

`import amp_dsl.rl` registers `amp_dsl/Skill-v0`:
`gymnasium.make("amp_dsl/Skill-v0", skill="skills/han_modular.mpnet", primitive="insert")`.
"""

import gymnasium

from amp_dsl.rl.env import AdaptivePrimitiveEnv

gymnasium.register(id="amp_dsl/Skill-v0", entry_point="amp_dsl.rl.env:AdaptivePrimitiveEnv")

__all__ = ["AdaptivePrimitiveEnv"]
