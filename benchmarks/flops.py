"""Floating-point operation count of an SX Function, from its expression graph.

CasADi evaluates (and code-generates) an SX Function as a flat list of scalar
instructions, one C statement each; ``f.instruction_id(k)`` is the operation of
instruction k. Counting convention:

* **1 flop each, arithmetic**: ``OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_NEG, OP_TWICE (2x),
  OP_SQ (x*x), OP_INV (1/x)``.
* **1 flop each, elementary functions**, also reported on their own because each costs
  tens of cycles in libm: ``OP_EXP, OP_LOG, OP_SQRT, OP_SIN, OP_COS, OP_TAN, OP_POW,
  OP_CONSTPOW``, the inverse and hyperbolic trigonometric functions, ``OP_ATAN2,
  OP_HYPOT, OP_ERF, OP_ERFINV, OP_EXPM1, OP_LOG1P``.
* **not flops**: data movement (``OP_INPUT, OP_OUTPUT, OP_CONST, OP_ASSIGN,
  OP_PARAMETER``) and comparisons, selections and sign manipulation (``OP_LT, OP_LE,
  OP_EQ, OP_NE, OP_NOT, OP_AND, OP_OR, OP_IF_ELSE_ZERO, OP_FABS, OP_SIGN, OP_COPYSIGN,
  OP_FMIN, OP_FMAX, OP_FLOOR, OP_CEIL, OP_FMOD, OP_REMAINDER``), counted as "other".
"""
from __future__ import annotations

from collections import Counter
from typing import Any

import casadi as ca


def _ops(*names: str) -> frozenset[int]:
    return frozenset(getattr(ca, f"OP_{n}") for n in names if hasattr(ca, f"OP_{n}"))


ARITHMETIC = _ops("ADD", "SUB", "MUL", "DIV", "NEG", "TWICE", "SQ", "INV")
ELEMENTARY = _ops("EXP", "LOG", "SQRT", "SIN", "COS", "TAN", "POW", "CONSTPOW", "ASIN", "ACOS", "ATAN",
                  "ATAN2", "SINH", "COSH", "TANH", "ASINH", "ACOSH", "ATANH", "HYPOT", "ERF", "ERFINV",
                  "EXPM1", "LOG1P")
MOVEMENT = _ops("INPUT", "OUTPUT", "CONST", "ASSIGN", "PARAMETER")
_NAMES = {getattr(ca, n): n.removeprefix("OP_") for n in dir(ca) if n.startswith("OP_")}


def count_flops(f: ca.Function) -> dict[str, Any]:
    """``{"flops", "arithmetic", "elementary", "other", "instructions", "by_op"}`` of SX ``f``."""
    if not f.is_a("SXFunction"):
        f = f.expand()
    ops = Counter(f.instruction_id(k) for k in range(f.n_instructions()))
    arith = sum(v for k, v in ops.items() if k in ARITHMETIC)
    elem = sum(v for k, v in ops.items() if k in ELEMENTARY)
    other = sum(v for k, v in ops.items() if k not in ARITHMETIC | ELEMENTARY | MOVEMENT)
    return {"flops": arith + elem, "arithmetic": arith, "elementary": elem, "other": other,
            "instructions": f.n_instructions(),
            "by_op": {_NAMES.get(k, str(k)): v for k, v in sorted(ops.items(), key=lambda kv: -kv[1])
                      if k not in MOVEMENT}}
