"""The frozen pydantic base shared by syntax nodes and the checked model."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

_set = object.__setattr__


class Frozen(BaseModel):
    """An immutable model with `make`, a validation-free constructor for trusted callers.

    The parser and the checker build tens of thousands of these per large
    skill; `make` does what `model_construct` does for plain models (no
    aliases, extras or private attributes) at a fraction of its cost. A test
    checks that both agree and that parsed trees validate.
    """

    model_config = ConfigDict(frozen=True, defer_build=True)

    @classmethod
    def make(cls, **values):
        defaults = cls.__dict__.get("_defaults")
        if defaults is None:
            defaults = {k: f.default for k, f in cls.model_fields.items() if not f.is_required()}
            type.__setattr__(cls, "_defaults", defaults)
        obj = cls.__new__(cls)
        _set(obj, "__dict__", {**defaults, **values})
        _set(obj, "__pydantic_fields_set__", set(values))
        _set(obj, "__pydantic_extra__", None)
        _set(obj, "__pydantic_private__", None)
        return obj
