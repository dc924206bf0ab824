"""What each algorithm's hyperparameters accept (type and range), as pure data checked before training.

The ranges follow what the stable-baselines3 2.x and sb3-contrib
constructors accept without failing or silently misbehaving later (for
instance PPO's advantage normalisation needs mini-batches of two or more).
A test asserts that every constructor argument of `ALGORITHMS` has an entry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Union

from amp_dsl.lang.algorithms import ALGORITHMS, PROJECT_KEYS, TQC_QUANTILES

Value = Union[bool, float, str, tuple]


@dataclass(frozen=True)
class Accepts:
    """A hyperparameter's values: a kind, an interval, and exceptions outside it.

    `low`/`high` bound numbers (None: unbounded), `open_low`/`open_high`
    exclude the bound itself; `specials` are numbers accepted outside the
    interval (`-1` for "as many as collected"); `words` are the strings
    accepted; `auto_float` also accepts `"auto_<initial value > 0>"`.
    """

    kind: str  # "number", "integer" or "boolean"
    low: Optional[float] = None
    high: Optional[float] = None
    open_low: bool = False
    open_high: bool = False
    specials: tuple[float, ...] = ()
    words: tuple[str, ...] = ()
    auto_float: bool = False

    def accepts(self, value: Value) -> bool:
        if isinstance(value, bool):
            return self.kind == "boolean"
        if isinstance(value, str):
            return value in self.words or (self.auto_float and _auto_initial(value))
        if isinstance(value, tuple) or self.kind == "boolean" or not math.isfinite(value):
            return False
        if self.kind == "integer" and value != int(value):
            return False
        if value in self.specials:
            return True
        if self.low is not None and (value < self.low or (self.open_low and value == self.low)):
            return False
        return self.high is None or not (value > self.high or (self.open_high and value == self.high))

    def describe(self) -> str:
        """In words, for the message: 'an integer >= 1 or -1', 'a number in (0, 1]'."""
        if self.kind == "boolean":
            return "`true` or `false`"
        noun = "an integer" if self.kind == "integer" else "a number"
        if self.low is not None and self.high is not None:
            text = (f"{noun} in {'(' if self.open_low else '['}{self.low:g}, "
                    f"{self.high:g}{')' if self.open_high else ']'}")
        elif self.low is not None:
            text = f"{noun} {'>' if self.open_low else '>='} {self.low:g}"
        elif self.high is not None:
            text = f"{noun} {'<' if self.open_high else '<='} {self.high:g}"
        else:
            text = noun
        alternatives = [f"{v:g}" for v in self.specials] + [f'"{w}"' for w in self.words]
        if self.auto_float:
            alternatives.append('"auto_<initial value>" (initial value > 0)')
        return text + "".join(f" or {a}" for a in alternatives)


def _auto_initial(text: str) -> bool:
    """SB3's `"auto_0.1"`: learned entropy coefficient starting at 0.1 (must be > 0)."""
    head, sep, tail = text.partition("_")
    if head != "auto" or not sep:
        return False
    try:
        initial = float(tail)
    except ValueError:
        return False
    return math.isfinite(initial) and initial > 0


POSITIVE = Accepts("number", low=0, open_low=True)
NON_NEGATIVE = Accepts("number", low=0)
UNIT_INTERVAL = Accepts("number", low=0, high=1)
BOOLEAN = Accepts("boolean")
COUNT = Accepts("integer", low=1)

#: the arguments shared by several algorithms, with one meaning each
COMMON: dict[str, Accepts] = {
    "learning_rate": POSITIVE,
    "gamma": UNIT_INTERVAL,
    "gae_lambda": UNIT_INTERVAL,
    "tau": Accepts("number", low=0, high=1, open_low=True),
    "n_steps": COUNT,
    "batch_size": COUNT,
    "n_epochs": COUNT,
    "buffer_size": COUNT,
    "train_freq": COUNT,
    "target_update_interval": COUNT,
    "policy_delay": COUNT,
    "stats_window_size": COUNT,
    "learning_starts": Accepts("integer", low=0),
    "gradient_steps": Accepts("integer", low=1, specials=(-1,)),
    "sde_sample_freq": Accepts("integer", low=1, specials=(-1,)),
    "clip_range": POSITIVE,
    "clip_range_vf": POSITIVE,
    "ent_coef": NON_NEGATIVE,
    "vf_coef": NON_NEGATIVE,
    "max_grad_norm": POSITIVE,
    "target_kl": POSITIVE,
    "rms_prop_eps": POSITIVE,
    "target_policy_noise": NON_NEGATIVE,
    "target_noise_clip": NON_NEGATIVE,
    "target_entropy": Accepts("number", words=("auto",)),
    "top_quantiles_to_drop_per_net": Accepts("integer", low=0),
    "normalize_advantage": BOOLEAN,
    "use_sde": BOOLEAN,
    "use_sde_at_warmup": BOOLEAN,
    "use_rms_prop": BOOLEAN,
    "optimize_memory_usage": BOOLEAN,
}

#: where an algorithm accepts something else than the common entry
_SPECIFIC: dict[str, dict[str, Accepts]] = {
    # advantage normalisation divides by the mini-batch's standard deviation
    "ppo": {"batch_size": Accepts("integer", low=2)},
    "recurrent_ppo": {"batch_size": Accepts("integer", low=2)},
    # a fixed coefficient, "auto" (learned from 1.0) or "auto_<initial value>"
    "sac": {"ent_coef": Accepts("number", low=0, words=("auto",), auto_float=True)},
    "tqc": {"ent_coef": Accepts("number", low=0, words=("auto",), auto_float=True),
            # each critic keeps its quantiles but these: dropping all leaves no target (the loss is NaN)
            "top_quantiles_to_drop_per_net": Accepts("integer", low=0, high=TQC_QUANTILES - 1)},
}

#: algorithm -> hyperparameter -> what it accepts
HYPERPARAMETERS: dict[str, dict[str, Accepts]] = {
    name: {arg: _SPECIFIC.get(name, {}).get(arg, COMMON.get(arg)) for arg in sorted(spec.arguments)}
    for name, spec in ALGORITHMS.items()
}


def fingerprint_refusal(name: str) -> Optional[str]:
    """Why `name` may not be replaced from outside the skill (a sweep's grid), or None."""
    if name in PROJECT_KEYS:
        return (f"part of a policy's fingerprint, so a policy trained with another `{name}` would not fit the "
                f"skill; write one skill file per `{name}`")
    return None
