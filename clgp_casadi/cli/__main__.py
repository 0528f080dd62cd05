"""``python -m clgp_casadi.cli``: the ``clgp`` program (:mod:`clgp_casadi.cli.program`)."""
from clgp_casadi.cli.program import run

run()
