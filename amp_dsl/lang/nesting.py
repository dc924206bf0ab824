"""How deep expressions may nest, and the measures of it that use no recursion.

The checker, the printer and the runtime's expression compiler recurse once
(two or three Python frames) per level of an expression. The limits keep the
deepest expression far below Python's default recursion limit of 1000 frames
and below the serialiser's depth limit, with room for the frames of a `use`
chain: a written expression nests at most MAX_WRITTEN_DEPTH levels (E001 from
the parser; split it into `signal`s), and an expression together with the
signals it reads, which the runtime computes as one, at most MAX_DEPTH
levels (E001 from the checker).
"""

from __future__ import annotations

from typing import Iterator, Optional

from amp_dsl.lang import nodes as n

#: levels of one written expression (a number or name is one level, `-x` two)
MAX_WRITTEN_DEPTH = 100
#: levels of an expression with the signals it reads expanded
MAX_DEPTH = 200

EXPRESSIONS = (n.Number, n.Name, n.Boolean, n.Negate, n.Binary, n.Compare, n.Logic, n.Not, n.Call)


def operands(node: n.Expr) -> tuple[n.Expr, ...]:
    """The direct sub-expressions of an expression node."""
    if isinstance(node, (n.Negate, n.Not)):
        return (node.operand,)
    if isinstance(node, (n.Binary, n.Logic)):
        return (node.left, node.right)
    if isinstance(node, n.Compare):
        return node.operands
    if isinstance(node, n.Call):
        return node.args
    return ()


def too_deep(root: n.Expr, limit: int = MAX_WRITTEN_DEPTH) -> Optional[n.Expr]:
    """The smallest sub-expression of `root` nesting more than `limit` levels, or None.

    Heights are computed in post-order with an explicit stack, so any depth is measured safely.
    """
    heights: dict[int, int] = {}
    stack: list[tuple[n.Expr, bool]] = [(root, False)]
    while stack:
        node, expanded = stack.pop()
        children = operands(node)
        if not expanded and children:
            stack.append((node, True))
            stack.extend((child, False) for child in children)
            continue
        height = 1 + max((heights[id(c)] for c in children), default=0)
        if height > limit:
            return node
        heights[id(node)] = height
    return None


def expression_roots(tree: n.Node) -> Iterator[n.Expr]:
    """Every outermost expression in a syntax tree (conditions, values, arguments), without recursion."""
    stack: list[object] = [tree]
    while stack:
        item = stack.pop()
        if isinstance(item, EXPRESSIONS):
            yield item
        elif isinstance(item, n.Node):
            stack.extend(item.__dict__.values())
        elif isinstance(item, tuple):
            stack.extend(item)


def names(root: n.Expr) -> Iterator[str]:
    """The one-part names an expression reads (params and signals), without recursion."""
    stack = [root]
    while stack:
        node = stack.pop()
        if isinstance(node, n.Name) and len(node.parts) == 1:
            yield node.parts[0]
        stack.extend(operands(node))


def message(depth_limit: int, signals: bool = False) -> str:
    """The E001 text for an expression nesting more than `depth_limit` levels."""
    if signals:
        return (f"this expression nests more than {depth_limit} levels deep counting the signals it reads, "
                "which are computed as part of it; shorten the chain of signals or simplify them")
    return (f"this expression nests more than {depth_limit} levels deep (each operator of a chain such as "
            "`a + b + c` is a level); split it into `signal`s (`signal part = ...`) and combine those")
