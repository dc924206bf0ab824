"""Units and dimensions of the language: the closed unit table and exponent algebra.

The language has a fixed set of units (docs/reference.md section 1), so a
dimension is a vector of integer exponents over length, mass, time and angle
(angle is kept as its own base so that `Nm/rad` differs from `N`). The table
is checked against pint in the test-suite; pint itself is not imported here
because its start-up alone exceeds the checker's whole budget.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import Decimal
from typing import Optional


@dataclass(frozen=True)
class Dim:
    """Exponents of (length, mass, time, angle)."""

    length: int = 0
    mass: int = 0
    time: int = 0
    angle: int = 0

    def __mul__(self, other: "Dim") -> "Dim":
        return Dim(self.length + other.length, self.mass + other.mass,
                   self.time + other.time, self.angle + other.angle)

    def __truediv__(self, other: "Dim") -> "Dim":
        return Dim(self.length - other.length, self.mass - other.mass,
                   self.time - other.time, self.angle - other.angle)

    def halved(self) -> "Dim | None":
        """The square root's dimension, or None if an exponent is odd."""
        exps = (self.length, self.mass, self.time, self.angle)
        if any(e % 2 for e in exps):
            return None
        return Dim(*(e // 2 for e in exps))

    @property
    def is_dimensionless(self) -> bool:
        return self == DIMENSIONLESS

    def describe(self) -> str:
        """A process expert's name for this dimension ('a force', 'length / time^3')."""
        if self in _NAMES:
            return _NAMES[self]
        return f"a quantity in {self.si_unit()}"

    def si_unit(self) -> str:
        """The SI unit the checked model stores values in ('m/s', 'N', '1')."""
        if self in _SI:
            return _SI[self]
        parts_up, parts_down = [], []
        for sym, exp in (("m", self.length), ("kg", self.mass), ("s", self.time), ("rad", self.angle)):
            target = parts_up if exp > 0 else parts_down
            if exp:
                target.append(sym if abs(exp) == 1 else f"{sym}^{abs(exp)}")
        up = "*".join(parts_up) or "1"
        return up + ("/" + "/".join(parts_down) if parts_down else "")


DIMENSIONLESS = Dim()
LENGTH = Dim(length=1)
MASS = Dim(mass=1)
TIME = Dim(time=1)
ANGLE = Dim(angle=1)
FREQUENCY = DIMENSIONLESS / TIME
LINEAR_VELOCITY = LENGTH / TIME
ANGULAR_VELOCITY = ANGLE / TIME
FORCE = MASS * LENGTH / TIME / TIME
TORQUE = FORCE * LENGTH
LINEAR_STIFFNESS = FORCE / LENGTH
ANGULAR_STIFFNESS = TORQUE / ANGLE

_NAMES = {
    DIMENSIONLESS: "a plain number",
    LENGTH: "a length",
    MASS: "a mass",
    TIME: "a time",
    ANGLE: "an angle",
    FREQUENCY: "a frequency",
    LINEAR_VELOCITY: "a linear velocity",
    ANGULAR_VELOCITY: "an angular velocity",
    FORCE: "a force",
    TORQUE: "a torque",
    LINEAR_STIFFNESS: "a linear stiffness",
    ANGULAR_STIFFNESS: "an angular stiffness",
}

_SI = {
    DIMENSIONLESS: "1",
    LENGTH: "m",
    MASS: "kg",
    TIME: "s",
    ANGLE: "rad",
    FREQUENCY: "Hz",
    LINEAR_VELOCITY: "m/s",
    ANGULAR_VELOCITY: "rad/s",
    FORCE: "N",
    TORQUE: "Nm",
    LINEAR_STIFFNESS: "N/m",
    ANGULAR_STIFFNESS: "Nm/rad",
}

_DEG = 3.141592653589793 / 180.0

#: unit symbol -> (factor to SI, dimension); docs/reference.md section 1
UNITS: dict[str, tuple[float, Dim]] = {
    "m": (1.0, LENGTH),
    "cm": (1e-2, LENGTH),
    "mm": (1e-3, LENGTH),
    "um": (1e-6, LENGTH),
    "rad": (1.0, ANGLE),
    "deg": (_DEG, ANGLE),
    "s": (1.0, TIME),
    "ms": (1e-3, TIME),
    "Hz": (1.0, FREQUENCY),
    "m/s": (1.0, LINEAR_VELOCITY),
    "cm/s": (1e-2, LINEAR_VELOCITY),
    "mm/s": (1e-3, LINEAR_VELOCITY),
    "rad/s": (1.0, ANGULAR_VELOCITY),
    "deg/s": (_DEG, ANGULAR_VELOCITY),
    "N": (1.0, FORCE),
    "Nm": (1.0, TORQUE),
    "N/m": (1.0, LINEAR_STIFFNESS),
    "N/mm": (1e3, LINEAR_STIFFNESS),
    "Nm/rad": (1.0, ANGULAR_STIFFNESS),
    "kg": (1.0, MASS),
    "g": (1e-3, MASS),
    "%": (1e-2, DIMENSIONLESS),
}

#: the units whose factor is a power of ten, and its exponent
_DECIMAL_EXPONENTS = {unit: exponent for unit, (factor, _) in UNITS.items()
                      if (exponent := round(math.log10(factor))) != 0 and float(f"1e{exponent}") == factor}


def to_si(value: float, unit: str, written: Optional[str] = None) -> float:
    """`value` (as `written`, where the number is a literal) in `unit`, in SI. A power-of-ten unit shifts
    the decimal and rounds once, so that `700 ms` is the double nearest 0.7, as `0.7 s` is, and
    `time >= 700 ms` holds on the tick it says (700 * 1e-3 is one step above it); other units multiply
    by their factor."""
    exponent = _DECIMAL_EXPONENTS.get(unit)
    if exponent is None or not math.isfinite(value):
        return value * UNITS[unit][0]
    return float(Decimal(written if written is not None else repr(value)).scaleb(exponent))


#: SI prefixes a person may put before one of the language's unprefixed units (`K` for `k` too)
_PREFIXES = {"G": 1e9, "M": 1e6, "k": 1e3, "K": 1e3, "d": 1e-1, "c": 1e-2, "m": 1e-3, "u": 1e-6, "n": 1e-9}
_UNPREFIXED = ("m", "rad", "s", "Hz", "m/s", "rad/s", "N", "Nm", "N/m", "Nm/rad", "g")
#: words people write for a unit the language spells otherwise (its symbol), or for a product of two
#: (the unit to write it in, and its factor)
_SPELLINGS: dict[str, "str | tuple[str, float]"] = {
    "degree": "deg", "degrees": "deg", "rads": "rad", "radian": "rad", "radians": "rad", "sec": "s", "secs": "s",
    "second": "s", "seconds": "s", "msec": "ms", "mms": "mm/s", "newton": "N", "newtons": "N", "kgs": "kg",
    "Nmm": ("Nm", 1e-3), "Ncm": ("Nm", 1e-2),
}


def unit_meant(word: str) -> "str | None":
    """How to write `word`, a word that is no unit of the language but reads like one, as a phrase
    ("the unit is `mm`"), or None. Never a unit of another dimension: `kN` is written in N with its factor
    (not "the unit is `N`", a thousandfold slip), `nm` in m (not as `Nm`), and a unit in another case is
    offered only where it measures the same (`Mm`: in m, or `mm` if that was meant)."""
    if word in UNITS:
        return None
    spelt = _SPELLINGS.get(word)
    if isinstance(spelt, tuple):
        return f"the language has no `{word}`: write the number in `{spelt[0]}` (1 {word} = {spelt[1]:g} {spelt[0]})"
    if spelt is not None:
        return f"the unit is `{spelt}`"
    same_case = next((u for u in UNITS if u.lower() == word.lower()), None)
    if word[:1] in _PREFIXES and word[1:] in _UNPREFIXED:
        base = word[1:]
        meant = (f", or `{same_case}` if that was meant" if same_case is not None and UNITS[same_case][1] ==
                 UNITS[base][1] else "")
        return (f"the language has no `{word}`: write the number in `{base}` (1 {word} = "
                f"{_PREFIXES[word[0]]:g} {base}){meant}")
    if same_case is not None:
        return f"the unit is `{same_case}` (units are written as the language spells them)"
    return None


def compound_unit(numerator: str, denominator: str) -> str:
    """What to write for `5 Nm/deg` (two units of the language that make none): the unit of their quotient's
    dimension, with the factor (1 Nm/deg = 57.2958 Nm/rad)."""
    (top, top_dim), (bottom, bottom_dim) = UNITS[numerator], UNITS[denominator]
    target = example_unit(top_dim / bottom_dim)
    written = f"`{numerator}/{denominator}` is not a unit of the language"
    if target not in UNITS:
        return f"{written}, nor any unit of its dimension"
    return f"{written}: write the number in `{target}` (1 {numerator}/{denominator} = " \
           f"{top / bottom / UNITS[target][0]:.6g} {target})"


LINEAR_AXES = ("x", "y", "z")
ANGULAR_AXES = ("a", "b", "c")
AXES = LINEAR_AXES + ANGULAR_AXES


def setpoint_dim(axis: str, mode: str) -> Dim:
    """Dimension of a set-point of `mode` on `axis` (docs/reference.md section 4)."""
    linear = axis in LINEAR_AXES
    if mode in ("position", "step"):
        return LENGTH if linear else ANGLE
    if mode == "velocity":
        return LINEAR_VELOCITY if linear else ANGULAR_VELOCITY
    if mode == "force":
        return FORCE if linear else TORQUE
    raise ValueError(mode)


def stiffness_dim(axis: str) -> Dim:
    return LINEAR_STIFFNESS if axis in LINEAR_AXES else ANGULAR_STIFFNESS


def speed_dim(axis: str) -> Dim:
    """Dimension of a `speed` on `axis`: a linear velocity on x y z, an angular one on a b c."""
    return setpoint_dim(axis, "velocity")


def quantity_text(value: float, dim: Dim) -> str:
    """An SI value in the unit a person would write it in (0.05 m/s as `50 mm/s`)."""
    unit = example_unit(dim)
    if unit == "1":
        return f"{value:g}"
    return f"{value / UNITS[unit][0]:g} {unit}" if unit in UNITS else f"{value:g} {unit}"


def example_unit(dim: Dim) -> str:
    """A unit a person would write for `dim`, for 'write 2 mm' style hints."""
    for symbol, (_, d) in UNITS.items():
        if d == dim and symbol in ("mm", "deg", "s", "Hz", "mm/s", "deg/s", "N", "Nm", "N/m", "Nm/rad", "kg"):
            return symbol
    return dim.si_unit()
