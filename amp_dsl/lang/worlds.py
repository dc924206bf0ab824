"""What the checker knows of the built-in worlds (docs/worlds.md) and of world files, as pure data."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

from amp_dsl.lang.diagnostics import did_you_mean
from amp_dsl.lang.files import FileProblem, read_bytes
from amp_dsl.lang.units import ANGLE, DIMENSIONLESS, FORCE, LENGTH, UNITS, Dim

#: the control loop's rate in every world (docs/runtime.md); decisions and filters are bounded by it
CONTROL_RATE_HZ = 1000.0


@dataclass(frozen=True)
class WorldParam:
    """A world parameter: a quantity (SI default, dimension, physical range) or a boolean.

    `low`/`high` (SI, inclusive) are the range in which the scene is
    physically meaningful and builds (docs/worlds.md, "Parameter ranges");
    `unit` is the unit messages show it in.
    """

    default: Union[float, bool]
    dim: Dim = DIMENSIONLESS
    unit: str = ""
    low: Optional[float] = None
    high: Optional[float] = None

    @property
    def is_bool(self) -> bool:
        return isinstance(self.default, bool)

    def shown(self, value: float) -> str:
        """`value` (SI) in the parameter's unit: '0.3 mm'."""
        factor = UNITS[self.unit][0] if self.unit else 1.0
        return f"{value / factor:g}" + (f" {self.unit}" if self.unit else "")

    def in_range(self, value: float) -> bool:
        return (self.low is None or value >= self.low) and (self.high is None or value <= self.high)

    @property
    def range_text(self) -> str:
        return f"[{self.shown(self.low)}, {self.shown(self.high)}]"


@dataclass(frozen=True)
class WorldSpec:
    name: str
    scene: str
    params: dict[str, WorldParam]
    objects: dict[str, tuple[str, ...]]  # object -> site names
    extends: str = ""
    overrides: dict[str, Union[float, bool]] = field(default_factory=dict)


def _mm(default: float, low: float, high: float) -> WorldParam:
    return WorldParam(default * 1e-3, LENGTH, "mm", low * 1e-3, high * 1e-3)


def _friction(default: float) -> WorldParam:
    """A Coulomb friction coefficient: 0 (frictionless) to 2 (rubber on rubber)."""
    return WorldParam(default, DIMENSIONLESS, "", 0.0, 2.0)


WORLDS: dict[str, WorldSpec] = {
    "surface": WorldSpec(
        "surface", "flat, rigid table",
        {"friction": _friction(0.5)},
        {"table": ("top",)},
    ),
    "peg_in_hole": WorldSpec(
        "peg_in_hole", "square peg held above a block with a square hole",
        {"peg": _mm(20, 5, 50), "clearance": _mm(0.3, 0.1, 3), "depth": _mm(20, 5, 50),
         "chamfer": _mm(0, 0, 5), "friction": _friction(0.3)},
        {"block": ("hole", "bottom")},
    ),
    "han_modular": WorldSpec(
        "han_modular", "connector module held above a frame slot with a snap-in detent",
        {"clearance": _mm(0.3, 0.1, 3), "chamfer": _mm(1, 0, 3),
         "snap_force": WorldParam(8.0, FORCE, "N", 0.0, 50.0), "friction": _friction(0.3)},
        {"frame": ("slot", "seat")},
    ),
    "gear_shaft": WorldSpec(
        "gear_shaft", "gear with a bore held above a shaft on a movable base",
        {"clearance": _mm(0.1, 0.1, 2), "key": WorldParam(True)},
        {"gear_base": ("shaft", "seat")},
    ),
    "slot_extraction": WorldSpec(
        "slot_extraction", "object seated in a slotted fixture, grasped",
        {"rotation": WorldParam(0.0, ANGLE, "deg", -2 * math.pi, 2 * math.pi), "friction": _friction(0.5)},
        {"fixture": ("slot",)},
    ),
}

Position = tuple[float, float, float]


@dataclass(frozen=True)
class WorldFile:
    """A user world file as read: the built-in world it extends, its parameter values as written, extra sites."""

    extends: str
    params: dict[str, object]
    sites: dict[str, dict[str, Position]]  # object -> site -> x y z (m, in the object's frame)


class WorldFileError(Exception):
    """A world file that cannot be read (E002) or names what does not exist (E060)."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


#: the keys a world file has at its top
_KEYS = ("extends", "params", "sites")


def read_world_file(path: Path, shown: Optional[str] = None) -> WorldFile:
    """Read a user world file; `shown` is its name in messages, as the skill writes it.

    The format is TOML (docs/worlds.md)::

        extends = "peg_in_hole"
        [params]
        clearance = "0.2 mm"
        [sites.block]
        corner = [0.01, 0.01, 0.0]    # metres in the object's frame

    Raises WorldFileError: E002 when it cannot be read or is malformed, E060
    when it names a world or object that does not exist.
    """
    shown = shown or str(path)
    try:
        data = tomllib.loads(read_bytes(path).decode("utf-8"))
    except FileProblem as problem:
        raise WorldFileError("E002", f"world file `{shown}` {problem}")
    except UnicodeDecodeError as error:
        raise WorldFileError("E002", f"world file `{shown}` is not UTF-8 text: {error}")
    except tomllib.TOMLDecodeError as error:
        raise WorldFileError("E002", f"world file `{shown}` is not valid TOML: {error}")
    unknown = [key for key in data if key not in _KEYS]
    if unknown:  # a misspelt table would otherwise be ignored without a word
        raise WorldFileError("E060", f"world file `{shown}` has unknown key `{unknown[0]}`"
                             + did_you_mean(unknown[0], _KEYS)
                             + "; it takes `extends`, [params] and [sites.OBJECT]")
    base = data.get("extends")
    if not isinstance(base, str) or base not in WORLDS:
        raise WorldFileError("E060", f"world file `{shown}` must say `extends = \"<world>\"` with one of "
                             + ", ".join(sorted(WORLDS)))
    params = data.get("params", {})
    if not isinstance(params, dict):
        raise WorldFileError("E002", f"world file `{shown}`: [params] must be a table")
    sites: dict[str, dict[str, Position]] = {}
    tables = data.get("sites") or {}
    if not isinstance(tables, dict):
        raise WorldFileError("E002", f"world file `{shown}`: [sites] must be a table of objects")
    for obj, entries in tables.items():
        if obj not in WORLDS[base].objects:
            raise WorldFileError("E060", f"world file `{shown}` adds sites to unknown object `{obj}`")
        if not isinstance(entries, dict):
            raise WorldFileError("E002", f"world file `{shown}`: [sites.{obj}] must be a table of sites")
        sites[obj] = {site: _position(shown, obj, site, value) for site, value in entries.items()}
    return WorldFile(base, params, sites)


#: how far from its object's origin a site of a world file may lie (the largest object, the table, is 0.7 m across)
MAX_SITE_OFFSET_M = 1.0


def _position(shown: str, obj: str, site: str, value: object) -> Position:
    if not (isinstance(value, list) and len(value) == 3
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
        raise WorldFileError("E002", f"world file `{shown}`: site `{obj}.{site}` needs [x, y, z] in metres, "
                             "three finite numbers")
    farthest = max(abs(v) for v in value)
    if farthest > MAX_SITE_OFFSET_M:
        raise WorldFileError("E060", f"world file `{shown}`: site `{obj}.{site}` lies {farthest:g} m "
                             f"from its object; a site is on the object, within {MAX_SITE_OFFSET_M:g} m of its origin")
    return (float(value[0]), float(value[1]), float(value[2]))
