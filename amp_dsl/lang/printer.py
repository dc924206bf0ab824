"""Canonical text of expressions: minimal parentheses, one space around operators."""

from __future__ import annotations

from amp_dsl.lang import nodes as n

_OR, _AND, _NOT, _COMPARE, _SUM, _PRODUCT, _UNARY, _ATOM = range(1, 9)


def number_text(node: n.Number) -> str:
    if node.unit is None:
        return node.text
    if node.unit == "%":
        return node.text + "%"
    return f"{node.text} {node.unit}"


def expression(node: n.Expr) -> str:
    """The canonical text of an expression (what `fmt` writes and the graph shows)."""
    return _print(node, 0)


def _wrap(text: str, own: int, needed: int) -> str:
    return f"({text})" if own < needed else text


def _print(node: n.Expr, needed: int) -> str:
    if isinstance(node, n.Number):
        return number_text(node)
    if isinstance(node, n.Name):
        return node.dotted
    if isinstance(node, n.Boolean):
        return "true" if node.value else "false"
    if isinstance(node, n.Call):
        args = ", ".join(_print(a, 0) for a in node.args)
        attrs = "".join("." + a for a in node.attrs)
        return f"{node.function}({args}){attrs}"
    if isinstance(node, n.Negate):
        return _wrap("-" + _print(node.operand, _UNARY), _UNARY, needed)
    if isinstance(node, n.Not):
        return _wrap("not " + _print(node.operand, _NOT), _NOT, needed)
    if isinstance(node, n.Binary):
        own = _SUM if node.op in "+-" else _PRODUCT
        text = f"{_print(node.left, own)} {node.op} {_print(node.right, own + 1)}"
        return _wrap(text, own, needed)
    if isinstance(node, n.Compare):
        parts = [_print(node.operands[0], _SUM)]
        for op, operand in zip(node.ops, node.operands[1:]):
            parts.append(f"{op} {_print(operand, _SUM)}")
        return _wrap(" ".join(parts), _COMPARE, needed)
    if isinstance(node, n.Logic):
        own = _OR if node.op == "or" else _AND
        text = f"{_print(node.left, own)} {node.op} {_print(node.right, own + 1)}"
        return _wrap(text, own, needed)
    raise TypeError(f"not an expression node: {type(node).__name__}")
