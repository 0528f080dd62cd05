"""``python -m clgp_casadi.cli``: the same as the ``clgp`` command."""
import sys

from clgp_casadi.cli import main

sys.exit(main())
