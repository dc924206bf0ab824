"""One adaptive primitive of a net as a Gymnasium environment.

`reset` applies the skill's randomization and runs the net from `start`
until the adaptive primitive is entered (other adaptive primitives use their
own policies); `step(action)` holds the action for one decision (1/rate) of
the primitive. Observations are the `observe` expressions, rewards the
`reward` terms. A stop condition of the primitive terminates the episode;
`horizon` decisions truncate it; with `horizon N fixed` the stop conditions
are ignored while training. `info["is_success"]` is the `success` predicate
when the episode ends.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Union

import gymnasium
import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.runtime.expressions import Compiler
from amp_dsl.runtime.interpreter import CONTROL_RATE_HZ, Runner
from amp_dsl.runtime.policy import (
    ZeroPolicy,
    adaptive_primitives,
    choose_policies,
    choose_primitive,
)
from amp_dsl.runtime.session import open_world

MAX_RESETS = 50  # episodes that fail before reaching the primitive are drawn again, this many times


def load_skill(skill: Union[str, Path, m.Skill], overrides: Optional[dict[str, str]] = None) -> m.Skill:
    if isinstance(skill, m.Skill):
        return skill
    from amp_dsl.pipeline import check_file

    result = check_file(Path(skill), overrides)
    if not result.ok:
        first = next(d for d in result.diagnostics if d.is_error)
        raise ValueError(f"{skill} does not check: {first.file}:{first.span.line}: {first.code} {first.message}")
    return result.model


class AdaptivePrimitiveEnv(gymnasium.Env):
    metadata = {"render_modes": []}

    def __init__(self, skill: Union[str, Path, m.Skill], primitive: Optional[str] = None, others: str = "zero",
                 training: bool = True, overrides: Optional[dict[str, str]] = None):
        self.model = load_skill(skill, overrides)
        owner, self.primitive = choose_primitive(self.model, primitive)
        self.key = (owner.file, self.primitive.name)
        learn = self.primitive.learn
        self.horizon = learn.horizon
        policies = choose_policies(self.model, others) if others != "zero" else {}
        for o, p in adaptive_primitives(self.model):
            policies.setdefault((o.file, p.name), ZeroPolicy(len(p.learned_axes)))
        self.world = open_world(self.model)
        self.runner = Runner(self.model, self.world, policies)
        self.runner.external = self.key
        self.runner.watch = self.key
        if training and learn.horizon_fixed:
            self.runner.ignore_stops = self.key
        compiled_skill = self.runner.skills[owner.file]
        compiled = compiled_skill.primitives[self.primitive.name]
        self._observe = compiled.observe
        self._signals = compiled_skill.signals
        compiler = Compiler(self._signals, 1.0 / CONTROL_RATE_HZ)
        self._reward = compiler.compile(learn.reward.expr)
        self._terminal = {event: compiler.compile(getattr(learn, f"reward_{event}").expr)
                          for event in ("success", "failure", "end") if getattr(learn, f"reward_{event}") is not None}
        self._success = compiler.compile(learn.success.expr) if learn.success is not None else None
        compiled.windows.extend(compiler.windows)  # windows in rewards are updated with the primitive's own
        n_actions, n_observations = len(self.primitive.learned_axes), len(learn.observe)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (n_actions,), dtype=np.float32)
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (n_observations,), dtype=np.float32)
        self.decisions = 0

    def set_spread(self, target: str, spread: float) -> None:
        """Training only: the spread of one randomize entry from the next episode on (curriculum)."""
        self.runner.spreads = {**(self.runner.spreads or {}), target: spread}

    def _observation(self) -> np.ndarray:
        return np.array([f(self._signals) for f in self._observe], dtype=np.float32)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        for _ in range(MAX_RESETS):
            self.runner.reset(int(self.np_random.integers(2**31 - 1)))
            self.runner.advance()
            if self.runner.awaiting_action and self.runner.current == self.key:
                self.decisions = 0
                return self._observation(), {}
        raise RuntimeError(f"{self.model.name}: {MAX_RESETS} episodes in a row ended before primitive "
                           f"`{self.primitive.name}` started; check the states before it")

    def step(self, action):
        runner = self.runner
        runner.act(np.asarray(action, dtype=float))
        self.decisions += 1
        runner.advance()
        s = self._signals
        reward = float(self._reward(s))
        terminated = runner.done or runner.current != self.key
        truncated = not terminated and self.decisions >= self.horizon
        info: dict = {}
        if terminated or truncated:
            success = bool(self._success(s)) if self._success is not None else runner.outcome == "success"
            info["is_success"] = success
            if terminated and success:
                event = "success"
            elif terminated and runner.outcome == "failure":
                event = "failure"
            else:
                event = "end"
            if event in self._terminal:
                reward += float(self._terminal[event](s))
            info["outcome"] = event
        return self._observation(), reward, terminated, truncated, info

    def close(self) -> None:
        self.world.close()
