"""The preload of a campaign worker: ``dask worker ADDRESS --preload clgp_casadi.campaign.worker``.

A worker that imports this when it starts has CasADi, the simulation and the verification
checks loaded before its first run, instead of paying those imports (about 0.6 s of CPU) in
the first run it gets.  A cluster that outlives campaigns then serves each one warm: the
runs find their compiled libraries in the compile cache the workers share
(``CLGP_CACHE_DIR``) and load each one once per worker process.
"""
from __future__ import annotations

import clgp_casadi.campaign.run  # noqa: F401  - execute_run, what a worker calls
import clgp_casadi.design  # noqa: F401
import clgp_casadi.loading  # noqa: F401
import clgp_casadi.reference  # noqa: F401
import clgp_casadi.simulation  # noqa: F401
import clgp_casadi.verification.checks  # noqa: F401
import clgp_casadi.verification.sampled_loop  # noqa: F401
import clgp_casadi.verification.trajectory  # noqa: F401
