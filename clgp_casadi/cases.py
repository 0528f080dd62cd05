"""The paper's simulation cases a-e (docs/theory.md section 7) and the ablations.

| case | weights                      | learning | disturbance | GP  | robust |
|------|------------------------------|----------|-------------|-----|--------|
| a    | fixed, wrong                 | no       | no          | no  | no     |
| b    | w(0) = 0                     | CL       | no          | no  | no     |
| c    | w(0) = 0                     | CL       | yes         | no  | no     |
| d    | fixed, wrong                 | no       | yes         | yes | yes    |
| e    | w(0) = 0                     | CL       | yes         | yes | yes    |

"Wrong" weights are w* scaled entrywise by (0.5, 1.3, 1.5, 0.5, 1.3, 1.5, ...): for the
paper's plant, w* = [1, -1, 0.5] gives the paper's [0.5, -1.3, 0.75].
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType

import numpy as np

from clgp_casadi.choices import Ablation, check_choice
from clgp_casadi.errors import ClgpError

WRONG_WEIGHT_FACTORS = (0.5, 1.3, 1.5)


@dataclass(frozen=True)
class Case:
    """Which parts of the law run: learning (w(0) = 0) or fixed wrong weights, the
    disturbance phase, the GP compensator and the robust term."""

    name: str
    learning: bool
    disturbance: bool
    gp: bool
    robust: bool
    description: str = ""

    def initial_weights(self, w_star: np.ndarray) -> np.ndarray:
        """w(0) = 0 when learning; otherwise the fixed wrong weights.

        Parameters
        ----------
        w_star : numpy.ndarray
            The true weights w* (m).

        Returns
        -------
        numpy.ndarray
            Zeros like ``w_star`` when ``learning``; else ``w*_i f_i`` with the factors
            ``WRONG_WEIGHT_FACTORS`` repeated to length m.
        """
        if self.learning:
            return np.zeros_like(w_star)
        f = np.resize(np.array(WRONG_WEIGHT_FACTORS), w_star.size)
        return w_star * f


#: The cases by name, read-only (``CASES["a"] = ...`` raises instead of changing every run).
CASES: Mapping[str, Case] = MappingProxyType({
    "a": Case("a", learning=False, disturbance=False, gp=False, robust=False,
              description="fixed wrong weights, no disturbance"),
    "b": Case("b", learning=True, disturbance=False, gp=False, robust=False,
              description="concurrent learning, no disturbance"),
    "c": Case("c", learning=True, disturbance=True, gp=False, robust=False,
              description="concurrent learning, disturbance from 10 s, no compensation"),
    "d": Case("d", learning=False, disturbance=True, gp=True, robust=True,
              description="fixed wrong weights, disturbance, GP + robust term"),
    "e": Case("e", learning=True, disturbance=True, gp=True, robust=True,
              description="concurrent learning, disturbance, GP + robust term"),
})


def get_case(name: str, ablation: Ablation = "none") -> Case:
    """Case by name, optionally with the GP-only or robust-only ablation applied.

    Parameters
    ----------
    name : str
        ``"a"``..``"e"`` (docs/theory.md section 7).
    ablation : {"none", "gp-only", "robust-only"}
        gp-only: GP on, robust term off; robust-only: the reverse.

    Returns
    -------
    Case

    Raises
    ------
    ClgpError
        An unknown case or ablation.
    """
    if name not in CASES:
        raise ClgpError("case", f"must be one of {', '.join(CASES)}, got {name!r}")
    case = CASES[name]
    check_choice("ablation", ablation, Ablation)
    if ablation == "none":
        return case
    if ablation == "gp-only":
        return replace(case, name=f"{name}+gp-only", gp=True, robust=False)
    return replace(case, name=f"{name}+robust-only", gp=False, robust=True)
