"""Values given from outside a skill's file (`--set`, a caller's `use ... with`), named where findings read them.

A finding in a used skill whose value its caller gave points at a line that
says `force push`; the number that broke the limit is written in another
file. So a finding about a value that reads such a param (directly, or
through params defined by it) ends with the value and where it was given:
`` (`push` = 150 N given at top.mpnet:3) ``, each param once, one
parenthesis per place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Optional

from amp_dsl.lang import nodes as n


@dataclass(frozen=True)
class Given:
    param: str
    value: str  # as written, with what it comes to when that is not a plain quantity
    origin: Optional[tuple[str, int]]  # the file and line of a `with` entry; None: `--set`


def literal(node: n.Expr) -> bool:
    """Whether a value as written is a plain quantity (`50 N`, `-5 mm`), which needs no evaluating."""
    return isinstance(node, n.Number) or (isinstance(node, n.Negate) and isinstance(node.operand, n.Number))


def suffix(given: Iterable[Given]) -> str:
    """`` (`a` = 1 N, `b` = 2 mm given at top.mpnet:3)``: each param once, grouped by where it was given."""
    groups: dict[Optional[tuple[str, int]], dict[str, str]] = {}
    for g in given:
        groups.setdefault(g.origin, {}).setdefault(g.param, g.value)
    return "".join(" (" + ", ".join(f"`{param}` = {value}" for param, value in params.items())
                   + (" from --set)" if origin is None else f" given at {origin[0]}:{origin[1]})")
                   for origin, params in groups.items())


def sources(params: list[n.Param], reads: dict[str, set[n.Span]], given: set[str]) -> dict[str, set[str]]:
    """Param -> the given params its value comes from: itself if it is given, else those its definition
    reads, through other params too (`param push2 = push * 2` comes from a given `push`)."""
    found = {name: {name} for name in given}
    changed = True
    while changed:  # params may be defined in any order
        changed = False
        for item in params:
            name = item.name.name
            if name in given:
                continue
            came = set().union(*(found.get(other, set()) for other, spans in reads.items()
                                 if other != name and any(s.within(item.value.span) for s in spans)))
            if came - found.get(name, set()):
                found[name] = found.get(name, set()) | came
                changed = True
    return found


def read_within(spans: tuple[n.Span, ...], reads: dict[str, set[n.Span]],
                came_from: dict[str, set[str]]) -> list[str]:
    """The given params that the values written at `spans` read, span by span, each in the order of its
    reads."""
    hits = sorted((k, read.line, read.column, source) for name, places in reads.items() if name in came_from
                  for read in places for k, span in enumerate(spans) if read.within(span)
                  for source in sorted(came_from[name]))
    return list(dict.fromkeys(source for *_, source in hits))
