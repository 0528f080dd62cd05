"""Safe parsing of a user's formula in t (e.g. ``--reference "0.5*sin(t)+0.2*sin(3.1*t)"``).

The text is parsed with :mod:`ast` and translated node by node into a CasADi SX expression;
nothing is ever evaluated as Python.  Allowed: numbers, the names ``t``, ``pi`` and ``e``,
``+ - * / **``, unary ``+ -``, parentheses and the functions of :data:`FUNCTIONS` with one
argument each.  Anything else is one :class:`~clgp_casadi.errors.ClgpError` naming it.
"""
from __future__ import annotations

import ast
import math
from collections.abc import Callable

import casadi as ca

from clgp_casadi.errors import ClgpError

#: The functions a formula may call (one argument each).
FUNCTIONS: dict[str, Callable[[ca.SX], ca.SX]] = {
    "sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "exp": ca.exp, "log": ca.log, "sqrt": ca.sqrt,
    "tanh": ca.tanh, "sinh": ca.sinh, "cosh": ca.cosh, "atan": ca.atan,
}
CONSTANTS = {"pi": math.pi, "e": math.e}
MAX_LENGTH = 2000  # characters; a formula longer than this is not a reference, it is an attack
_BINARY = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
           ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a ** b}
_UNARY = {ast.USub: lambda a: -a, ast.UAdd: lambda a: a}


def parse_expression(text: str, t: ca.SX, field: str = "reference") -> ca.SX:
    """The SX expression of ``text``, a formula in the scalar symbol ``t`` (see the module doc).

    Parameters
    ----------
    text : str
        The formula, at most ``MAX_LENGTH`` characters.
    t : casadi.SX
        The scalar time symbol the name ``t`` maps to.
    field : str, optional
        Name for the error message (default ``"reference"``).

    Returns
    -------
    casadi.SX
        The expression r(t).

    Raises
    ------
    ClgpError
        ``field``, for an empty or too long text, a syntax error, a name, function, operator or
        constant outside the whitelist, a call with other than one argument, too deep nesting,
        or an invalid constant sub-expression (``1/0``, ``10.0**400``).
    """
    if not isinstance(text, str) or not text.strip():
        raise ClgpError(field, f"must be a formula in t, got {text!r}")
    if len(text) > MAX_LENGTH:
        raise ClgpError(field, f"is longer than {MAX_LENGTH} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
        _check_literals(tree, text.strip(), field)
        return ca.SX(_translate(tree.body, t, field))
    except ClgpError:
        raise
    except SyntaxError as exc:
        raise ClgpError(field, f"is not a valid formula ({exc.msg} at column {exc.offset}): {text!r}") from None
    except RecursionError:
        raise ClgpError(field, "is nested too deeply") from None
    except (OverflowError, ZeroDivisionError, ValueError) as exc:  # constant sub-expressions: 1/0, 10.0**400
        raise ClgpError(field, f"has an invalid constant sub-expression ({exc}): {text!r}") from None


def _check_literals(tree: ast.AST, text: str, field: str) -> None:
    """Every number literal is a finite double that is 0 only when written as 0 (``1e309`` is inf and
    ``1e-400`` is 0 in floating point: a formula written with them is not the one computed)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            literal = ast.get_source_segment(text, node) or repr(node.value)
            try:
                value = float(node.value)
            except OverflowError:
                value = math.inf
            if not math.isfinite(value):
                raise ClgpError(field, f"the number {literal} overflows to {value} in double precision: {text!r}")
            mantissa = literal.lower().split("e")[0]
            if value == 0 and any(c in "123456789" for c in mantissa):
                raise ClgpError(field, f"the number {literal} underflows to 0 in double precision: {text!r}")


def _translate(node: ast.AST, t: ca.SX, field: str) -> ca.SX | float:
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ClgpError(field, f"may contain only real numbers, got {node.value!r}")
        return float(node.value)
    if isinstance(node, ast.Name):
        if node.id == "t":
            return t
        if node.id in CONSTANTS:
            return CONSTANTS[node.id]
        raise ClgpError(field, f"unknown name {node.id!r} (allowed: t, {', '.join(CONSTANTS)}, "
                        f"and the functions {', '.join(FUNCTIONS)})")
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        return _BINARY[type(node.op)](_translate(node.left, t, field), _translate(node.right, t, field))
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        return _UNARY[type(node.op)](_translate(node.operand, t, field))
    if isinstance(node, ast.Call):
        name = node.func.id if isinstance(node.func, ast.Name) else None
        if name not in FUNCTIONS:
            raise ClgpError(field, f"may call only {', '.join(FUNCTIONS)}, got {ast.unparse(node.func)!r}")
        if len(node.args) != 1 or node.keywords:
            raise ClgpError(field, f"{name}() takes exactly one argument")
        return FUNCTIONS[name](ca.SX(_translate(node.args[0], t, field)))
    raise ClgpError(field, f"may use only numbers, t, + - * / ** and {', '.join(FUNCTIONS)}; "
                    f"got {ast.unparse(node)!r}")
