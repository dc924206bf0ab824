"""amp_dsl: Manipulation Primitive Nets as a language, run and learned in simulation."""

__version__ = "0.1.0"
