"""Compile CasADi Functions to C shared libraries, load them back, cache them (a leaf module).

Caching: a library's file name carries a hash of the generated source, the compiler (its
path and ``--version`` text), its flags and the CasADi version, ``{name}_{hash16}.so``. An
unchanged source reuses the library; any change gives a new file name, so a stale library
is never loaded (this also sidesteps the dynamic loader, which returns an already loaded
library for a path it has seen). Every library is compiled to a private temporary file and
renamed into place atomically, so a concurrent reader never sees half a library. A cached
library is checked when loaded back (it must load and have the Function's signature); one
that fails is removed and rebuilt, so a damaged cache heals instead of failing every later
run. Sources are generated in a private directory first, so concurrent builds of the same
name in one directory cannot compile each other's source. Nothing is compiled at import
time and the working directory is never changed.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

from clgp_casadi.c_compiler import C_IDENTIFIER, compile_sources, default_cache_dir
from clgp_casadi.errors import ClgpError, CompileError

__all__ = ["CompileError", "build_library", "compile_function", "compile_library", "generate_source",
           "load_external"]



def generate_source(functions: Sequence[ca.Function], name: str, directory: Path, *,
                    with_jacobians: bool = False, real: str = "double") -> Path:
    """Write ``functions`` into ``directory/{name}.c`` and ``{name}.h``; return the C path.

    Uses ``ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": real})``
    and ``generate(prefix)`` with an explicit directory prefix (no chdir). With
    ``with_jacobians``, each ``f.jacobian()`` (named ``jac_{f}``) is emitted too, which is
    what lets ``ca.external`` differentiate the loaded ``f`` once.

    Parameters
    ----------
    functions : sequence of casadi.Function
        The Functions to generate, at least one, with unique names.
    name : str
        Base name of the C and header files; a C identifier.
    directory : Path
        Output directory (created if missing).
    with_jacobians : bool, optional
        Also generate each Function's Jacobian (default False).
    real : {"double", "float"}, optional
        The C type ``casadi_real`` of every number (default double).

    Returns
    -------
    Path
        ``directory/{name}.c``.

    Raises
    ------
    ClgpError
        If ``name`` is not a C identifier, ``functions`` is empty or its names repeat.
    """
    if not C_IDENTIFIER.match(name):
        raise ClgpError("name", f"must be a C identifier, got {name!r}")
    if not functions:
        raise ClgpError("functions", "must contain at least one CasADi Function")
    fnames = [f.name() for f in functions]
    if len(set(fnames)) != len(fnames):
        raise ClgpError("functions", f"names must be unique, got {fnames}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    if real not in ("double", "float"):
        raise ClgpError("real", f"must be double or float, got {real!r}")
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": real})
    for f in functions:
        gen.add(f)
        if with_jacobians:
            gen.add(f.jacobian())
    gen.generate(str(directory) + os.sep)
    return directory / f"{name}.c"


def compile_library(c_file: Path, name: str, directory: Path, *, compiler: str = "gcc",
                    extra_flags: Sequence[str] = (), rebuild: bool = False) -> Path:
    """Compile ``c_file`` to ``directory/{name}_{key}.so`` (gcc, :data:`BASE_FLAGS`).

    ``key`` is :func:`library_key`; an existing library of that name is reused unless
    ``rebuild``. The build is :func:`compile_sources` of the one file (its headers are found
    in its directory): an argument list (no shell), a private directory, an atomic rename.

    Parameters
    ----------
    c_file : Path
        The C source to compile.
    name : str
        Base name of the library.
    directory : Path
        Output directory (created if missing).
    compiler : str, optional
        Compiler command (default ``"gcc"``).
    extra_flags : sequence of str, optional
        Flags appended after :data:`BASE_FLAGS` (they are part of the key).
    rebuild : bool, optional
        Compile even if the library exists (default False).

    Returns
    -------
    Path
        The library path.

    Raises
    ------
    CompileError
        If the compiler is not found on PATH or compilation fails (with its stderr).
    """
    c_file = Path(c_file)
    # one C file, its headers found beside it: the project build with one translation unit
    return compile_sources({c_file.name: c_file.read_bytes()}, [c_file.name], name, directory, compiler=compiler,
                           extra_flags=extra_flags, include_dirs=[c_file.parent], rebuild=rebuild)


def build_library(functions: Sequence[ca.Function], name: str, directory: Path, *,
                  compiler: str = "gcc", extra_flags: Sequence[str] = (),
                  with_jacobians: bool = False, rebuild: bool = False) -> Path:
    """Generate ``functions`` into one C file and compile it to a shared library.

    Returns ``directory/{name}_{key}.so`` (:func:`compile_library`); ``directory/{name}.c``
    and ``.h`` are left beside it. The source is generated in a private directory and
    compiled from there, so parallel builds cannot mix sources.

    Parameters
    ----------
    functions : sequence of casadi.Function
        The Functions to put in the library (see :func:`generate_source`).
    name : str
        Base name of the source and library; a C identifier.
    directory : Path
        Output directory (created if missing).
    compiler : str, optional
        Compiler command (default ``"gcc"``).
    extra_flags : sequence of str, optional
        Flags appended after :data:`BASE_FLAGS`.
    with_jacobians : bool, optional
        As in :func:`generate_source` (default False).
    rebuild : bool, optional
        Compile even if the library exists (default False).

    Returns
    -------
    Path
        The library path.

    Raises
    ------
    ClgpError
        As :func:`generate_source`.
    CompileError
        As :func:`compile_library`.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{name}-", dir=directory) as private:
        c_file = generate_source(functions, name, Path(private), with_jacobians=with_jacobians)
        lib = compile_library(c_file, name, directory, compiler=compiler, extra_flags=extra_flags,
                              rebuild=rebuild)
        for src in (c_file, c_file.with_suffix(".h")):
            os.replace(src, directory / src.name)
    return lib


def load_external(fname: str, lib_path: Path) -> ca.Function:
    """Load Function ``fname`` from the compiled library ``lib_path`` with ``ca.external``.

    Parameters
    ----------
    fname : str
        Name of the Function in the library.
    lib_path : Path
        The shared library.

    Returns
    -------
    casadi.Function
        The loaded external Function.

    Raises
    ------
    ClgpError
        If ``lib_path`` is not a file.
    RuntimeError
        From ``ca.external`` if the library does not load or lacks ``fname``.
    """
    lib_path = Path(lib_path)
    if not lib_path.is_file():
        raise ClgpError("lib_path", f"no such library: {lib_path}")
    return ca.external(fname, str(lib_path))


def same_signature(f: ca.Function, g: ca.Function) -> bool:
    """Whether ``g`` has ``f``'s input/output names and sparsity patterns.

    Parameters
    ----------
    f, g : casadi.Function
        The Functions to compare.

    Returns
    -------
    bool
        True if the numbers, names and sparsities of inputs and outputs all match.
    """
    if (f.n_in(), f.n_out()) != (g.n_in(), g.n_out()) or f.name_in() != g.name_in() \
            or f.name_out() != g.name_out():
        return False
    return all(f.sparsity_in(i) == g.sparsity_in(i) for i in range(f.n_in())) and \
        all(f.sparsity_out(i) == g.sparsity_out(i) for i in range(f.n_out()))


def compile_function(f: ca.Function, directory: Path | None = None, *,
                     compiler: str = "gcc") -> ca.Function:
    """``f`` compiled to C (cached by :func:`library_key` in ``directory``) and loaded back.

    The result is a ``ca.external`` with the same inputs and outputs, evaluating the
    same operations in double precision; ``Function.buffer()`` works on it as on ``f``.
    Load-back check: a cached library that does not load, or whose Function does not have
    ``f``'s signature, is rebuilt once (a damaged or foreign file never sticks).

    Parameters
    ----------
    f : casadi.Function
        The Function to compile; its name must be a C identifier.
    directory : Path, optional
        Library cache; None (default) means :func:`default_cache_dir`.
    compiler : str, optional
        Compiler command (default ``"gcc"``).

    Returns
    -------
    casadi.Function
        The loaded external Function.

    Raises
    ------
    CompileError
        If compilation fails, the compiler is missing, or the rebuilt library still lacks
        ``f``'s signature.
    ClgpError
        If ``f``'s name is not a C identifier.
    RuntimeError
        From ``ca.external`` if the rebuilt library does not load.
    """
    directory = default_cache_dir() if directory is None else Path(directory)
    lib = build_library([f], f.name(), directory, compiler=compiler)
    with contextlib.suppress(RuntimeError):  # a cached library that does not load: rebuilt below
        loaded = load_external(f.name(), lib)
        if same_signature(f, loaded):
            return loaded
    lib = build_library([f], f.name(), directory, compiler=compiler, rebuild=True)
    loaded = load_external(f.name(), lib)
    if not same_signature(f, loaded):
        raise CompileError(f"library {lib} does not provide {f.name()} with its signature")
    return loaded


