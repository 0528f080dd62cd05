"""C code generation and compilation of CasADi Functions.

All C generation lives here: collect the Functions, emit them into ONE C file (plus its
header) with predictable names, compile it to a shared library and load it back with
``ca.external``. Nothing is compiled at import time, and the working directory is never
changed: CasADi writes to an explicit path prefix.

Caching: the library file name carries a hash of the generated source, the compiler and
its flags, ``{name}_{hash16}.so``. An unchanged source reuses the library; any change
gives a new file name, so a stale library is never loaded (this also sidesteps the
dynamic loader, which returns an already loaded library for a path it has seen).
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Sequence

import casadi as ca

from clgp_casadi.errors import ClgpError

#: Flags every build uses: strict ISO C99, all warnings as errors (as CasADi's own tests).
#: ``-Wno-unused-parameter`` is the one exception, and needed: CasADi's generated
#: functions share one signature ``(arg, res, iw, w, mem)`` and leave some of it unused.
BASE_FLAGS: tuple[str, ...] = ("-O3", "-fPIC", "-shared", "-std=c99", "-Wall", "-Wextra",
                               "-Werror", "-pedantic", "-Wno-unused-parameter")
_C_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class CompileError(RuntimeError):
    """The C compiler failed (``stderr`` holds its message) or was not found."""

    def __init__(self, message: str, stderr: str = "") -> None:
        self.stderr = stderr
        super().__init__(message + (f"\n{stderr}" if stderr else ""))


def find_compiler(compiler: str = "gcc") -> str | None:
    """Absolute path of ``compiler`` on PATH, or None."""
    return shutil.which(compiler)


def generate_source(functions: Sequence[ca.Function], name: str, directory: Path, *,
                    with_jacobians: bool = False) -> Path:
    """Write ``functions`` into ``directory/{name}.c`` and ``{name}.h``; return the C path.

    Uses ``ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": "double"})``
    and ``generate(prefix)`` with an explicit directory prefix (no chdir). With
    ``with_jacobians``, each ``f.jacobian()`` (named ``jac_{f}``) is emitted too, which is
    what lets ``ca.external`` differentiate the loaded ``f`` once.
    """
    if not _C_NAME.match(name):
        raise ClgpError("name", f"must be a C identifier, got {name!r}")
    if not functions:
        raise ClgpError("functions", "must contain at least one CasADi Function")
    fnames = [f.name() for f in functions]
    if len(set(fnames)) != len(fnames):
        raise ClgpError("functions", f"names must be unique, got {fnames}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": "double"})
    for f in functions:
        gen.add(f)
        if with_jacobians:
            gen.add(f.jacobian())
    gen.generate(str(directory) + os.sep)
    return directory / f"{name}.c"


def build_library(functions: Sequence[ca.Function], name: str, directory: Path, *,
                  compiler: str = "gcc", extra_flags: Sequence[str] = (),
                  with_jacobians: bool = False) -> Path:
    """Generate ``functions`` into one C file and compile it to a shared library.

    Returns ``directory/{name}_{hash}.so``; the hash covers the C source, the compiler and
    all flags (:data:`BASE_FLAGS` + ``extra_flags``), so a cached library is reused exactly
    when it was built from the same input. Raises :class:`CompileError` with the
    compiler's stderr if compilation fails or the compiler is missing. ``with_jacobians``
    as in :func:`generate_source`.
    """
    c_file = generate_source(functions, name, directory, with_jacobians=with_jacobians)
    cc = find_compiler(compiler)
    if cc is None:
        raise CompileError(f"C compiler {compiler!r} not found on PATH")
    flags = list(BASE_FLAGS) + [str(f) for f in extra_flags]
    digest = hashlib.sha256()
    for part in (c_file.read_bytes(), compiler.encode(), "\0".join(flags).encode()):
        digest.update(part)
        digest.update(b"\0")
    lib = c_file.with_name(f"{name}_{digest.hexdigest()[:16]}.so")
    if lib.exists():
        return lib
    tmp = lib.with_name(f".{lib.name}.{os.getpid()}.tmp")
    cmd = [cc, *flags, str(c_file), "-o", str(tmp), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise CompileError(f"compiling {c_file} failed ({' '.join(cmd)})", proc.stderr)
    os.replace(tmp, lib)  # atomic: a concurrent reader sees no half-written library
    return lib


def load_external(fname: str, lib_path: Path) -> ca.Function:
    """Load Function ``fname`` from the compiled library ``lib_path`` with ``ca.external``."""
    lib_path = Path(lib_path)
    if not lib_path.is_file():
        raise ClgpError("lib_path", f"no such library: {lib_path}")
    return ca.external(fname, str(lib_path))
