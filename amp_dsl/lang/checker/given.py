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
from typing import Iterable

from amp_dsl.lang import nodes as n


@dataclass(frozen=True)
class Given:
    param: str
    value: str  # as written, with what it comes to when that is not a plain quantity
    where: str  # "from --set", "given at top.mpnet:3", or in the file the finding is in "given at line 3"


def literal(node: n.Expr) -> bool:
    """Whether a value as written is a plain quantity (`50 N`, `-5 mm`), which needs no evaluating."""
    return isinstance(node, n.Number) or (isinstance(node, n.Negate) and isinstance(node.operand, n.Number))


def suffix(given: Iterable[Given]) -> str:
    """`` (`a` = 1 N, `b` = 2 mm given at top.mpnet:3)``: each param once, grouped by where it was given."""
    groups: dict[str, dict[str, str]] = {}
    for g in given:
        groups.setdefault(g.where, {}).setdefault(g.param, g.value)
    return "".join(" (" + ", ".join(f"`{param}` = {value}" for param, value in params.items()) + f" {where})"
                   for where, params in groups.items())


def sources(params: list[n.Param], reads: dict[str, set[n.Span]], given: set[str]) -> dict[str, list[str]]:
    """Param -> the given params its value comes from, in the order its definition reads them: itself if it
    is given, else those its definition reads, through other params too (`param push2 = push * 2` comes from
    a given `push`)."""
    found = {name: [name] for name in given}
    changed = True
    while changed:  # params may be defined in any order
        changed = False
        for item in params:
            name = item.name.name
            if name in given:
                continue
            inside = sorted((s.line, s.column, other) for other, spans in reads.items() if other != name
                            for s in spans if s.within(item.value.span))
            came = [source for *_, other in inside for source in found.get(other, ())]
            if set(came) - set(found.get(name, ())):
                found[name] = list(dict.fromkeys([*found.get(name, ()), *came]))
                changed = True
    return found


def read_within(spans: tuple[n.Span, ...], reads: dict[str, set[n.Span]],
                came_from: dict[str, list[str]]) -> list[str]:
    """The given params that the values written at `spans` read, span by span, each in the order of its
    reads."""
    hits = sorted((k, read.line, read.column, name) for name, places in reads.items() if name in came_from
                  for read in places for k, span in enumerate(spans) if read.within(span))
    return list(dict.fromkeys(source for *_, name in hits for source in came_from[name]))
