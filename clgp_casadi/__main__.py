"""``python -m clgp_casadi``: the ``clgp`` program."""
from clgp_casadi.cli.program import run

run()
