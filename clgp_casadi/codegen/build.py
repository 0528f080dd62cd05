"""Compile CasADi Functions to C shared libraries, load them back, cache them (a leaf module).

Caching: a library's file name carries a hash of the generated source, the compiler and
its flags, ``{name}_{hash16}.so``. An unchanged source reuses the library; any change
gives a new file name, so a stale library is never loaded (this also sidesteps the
dynamic loader, which returns an already loaded library for a path it has seen). Sources
are generated in a private directory first, so concurrent builds of the same name in
one directory cannot compile each other's source. Nothing is compiled at import time and
the working directory is never changed.
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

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


def compile_library(c_file: Path, name: str, directory: Path, *, compiler: str = "gcc",
                    extra_flags: Sequence[str] = ()) -> Path:
    """Compile ``c_file`` to ``directory/{name}_{hash16}.so`` (gcc, :data:`BASE_FLAGS`).

    The hash covers the source bytes, the compiler and every flag; an existing library
    of that name is reused. The compiler gets an argument list (no shell) and writes a
    temporary file that is renamed atomically. Raises :class:`CompileError` with the
    compiler's stderr if compilation fails or the compiler is missing.
    """
    cc = find_compiler(compiler)
    if cc is None:
        raise CompileError(f"C compiler {compiler!r} not found on PATH")
    flags = list(BASE_FLAGS) + [str(f) for f in extra_flags]
    digest = hashlib.sha256()
    for part in (Path(c_file).read_bytes(), compiler.encode(), "\0".join(flags).encode()):
        digest.update(part)
        digest.update(b"\0")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    lib = directory / f"{name}_{digest.hexdigest()[:16]}.so"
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


def build_library(functions: Sequence[ca.Function], name: str, directory: Path, *,
                  compiler: str = "gcc", extra_flags: Sequence[str] = (),
                  with_jacobians: bool = False) -> Path:
    """Generate ``functions`` into one C file and compile it to a shared library.

    Returns ``directory/{name}_{hash}.so`` (:func:`compile_library`); ``directory/{name}.c``
    and ``.h`` are left beside it. The source is generated in a private directory and
    compiled from there, so parallel builds cannot mix sources. ``with_jacobians`` as in
    :func:`generate_source`.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{name}-", dir=directory) as private:
        c_file = generate_source(functions, name, Path(private), with_jacobians=with_jacobians)
        lib = compile_library(c_file, name, directory, compiler=compiler, extra_flags=extra_flags)
        for src in (c_file, c_file.with_suffix(".h")):
            os.replace(src, directory / src.name)
    return lib


def load_external(fname: str, lib_path: Path) -> ca.Function:
    """Load Function ``fname`` from the compiled library ``lib_path`` with ``ca.external``."""
    lib_path = Path(lib_path)
    if not lib_path.is_file():
        raise ClgpError("lib_path", f"no such library: {lib_path}")
    return ca.external(fname, str(lib_path))


def default_cache_dir() -> Path:
    """Library cache: ``$CLGP_CACHE_DIR``, else ``$XDG_CACHE_HOME/clgp_casadi`` (~/.cache)."""
    if os.environ.get("CLGP_CACHE_DIR"):
        return Path(os.environ["CLGP_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "clgp_casadi"


def compile_function(f: ca.Function, directory: Path | None = None, *,
                     compiler: str = "gcc") -> ca.Function:
    """``f`` compiled to C (cached by source hash in ``directory``) and loaded back.

    The result is a ``ca.external`` with the same inputs and outputs, evaluating the
    same operations in double precision; ``Function.buffer()`` works on it as on ``f``.
    """
    directory = default_cache_dir() if directory is None else Path(directory)
    return load_external(f.name(), build_library([f], f.name(), directory, compiler=compiler))


