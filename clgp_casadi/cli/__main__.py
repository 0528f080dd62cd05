"""``python -m clgp_casadi.cli``: the same as the ``clgp`` command."""
from clgp_casadi.cli import run

run()
