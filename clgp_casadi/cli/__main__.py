"""``python -m clgp_casadi.cli``: the ``clgp`` program (:mod:`clgp_casadi.program`)."""
from clgp_casadi.program import run

run()
