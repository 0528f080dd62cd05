"""``python -m clgp_casadi``: the ``clgp`` program."""
from clgp_casadi.program import run

run()
