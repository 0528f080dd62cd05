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
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path

import casadi as ca

from clgp_casadi.errors import ClgpError, CompileError

__all__ = ["BASE_FLAGS", "CompileError", "build_library", "compile_function", "compile_library",
           "compile_sources", "default_cache_dir", "find_compiler", "generate_source", "load_external"]

#: Flags every build uses: strict ISO C99, all warnings as errors (as CasADi's own tests).
#: ``-Wno-unused-parameter`` is the one exception, and needed: CasADi's generated
#: functions share one signature ``(arg, res, iw, w, mem)`` and leave some of it unused.
#: ``-fno-semantic-interposition`` lets gcc inline and call CasADi's static helpers
#: (``casadi_sq``, ...) directly inside the ``-fPIC`` library instead of through the PLT.
BASE_FLAGS: tuple[str, ...] = ("-O3", "-fPIC", "-fno-semantic-interposition", "-shared", "-std=c99",
                               "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wno-unused-parameter")
_C_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def find_compiler(compiler: str = "gcc") -> str | None:
    """Absolute path of ``compiler`` on PATH, or None.

    Parameters
    ----------
    compiler : str, optional
        Compiler command name or path (default ``"gcc"``).

    Returns
    -------
    str or None
        The path ``shutil.which`` finds, or None if there is none.
    """
    return shutil.which(compiler)


def require_compiler(compiler: str = "gcc") -> str:
    """The path of ``compiler``, or the one-line error naming what is missing.

    Parameters
    ----------
    compiler : str, optional
        Command name or path (default gcc).

    Returns
    -------
    str
        The resolved path (:func:`find_compiler`).

    Raises
    ------
    CompileError
        If it is not found on PATH.
    """
    cc = find_compiler(compiler)
    if cc is None:
        raise CompileError(f"C compiler {compiler!r} not found on PATH (simulate and codegen --compile need one; "
                           "install gcc, or set CC)")
    return cc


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
    if not _C_NAME.match(name):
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


@lru_cache(maxsize=8)
def compiler_identity(cc: str) -> str:
    """``cc --version`` (first line), part of the cache key: a compiler upgrade rebuilds.

    Parameters
    ----------
    cc : str
        Compiler path.

    Returns
    -------
    str
        ``"{cc} {first line of --version}"``, or just ``cc`` if it cannot be run (or times
        out after 30 s).
    """
    try:
        proc = subprocess.run([cc, "--version"], capture_output=True, text=True, check=False, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return cc
    return f"{cc} {(proc.stdout.splitlines() or [''])[0]}"


def library_key(source: bytes, cc: str, flags: Sequence[str]) -> str:
    """16 hex digits of sha256 over the source, the compiler identity, flags and CasADi version.

    Parameters
    ----------
    source : bytes
        The C source.
    cc : str
        Compiler path (hashed through :func:`compiler_identity`).
    flags : sequence of str
        Compiler flags, in order.

    Returns
    -------
    str
        The first 16 hex digits of the digest.
    """
    digest = hashlib.sha256()
    for part in (source, compiler_identity(cc).encode(), "\0".join(flags).encode(),
                 ca.CasadiMeta.version().encode()):
        digest.update(part)
        digest.update(b"\0")
    return digest.hexdigest()[:16]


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


def default_cache_dir() -> Path:
    """Library cache: ``$CLGP_CACHE_DIR``, else ``$XDG_CACHE_HOME/clgp_casadi`` (~/.cache)."""
    if os.environ.get("CLGP_CACHE_DIR"):
        return Path(os.environ["CLGP_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "clgp_casadi"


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


def compile_sources(files: Mapping[str, bytes], c_files: Sequence[str], name: str, directory: Path, *,
                    compiler: str = "gcc", extra_flags: Sequence[str] = (), include_dirs: Sequence[Path] = (),
                    rebuild: bool = False) -> Path:
    """Compile a small C project (several files) to ``directory/{name}_{key}.so``.

    The files are written to a private directory and compiled from there with ``-I`` on it;
    ``key`` hashes every file (name and contents, sorted by name), the compiler identity, the
    flags and the CasADi version, so any change gives a new library and an unchanged project
    reuses the cached one.

    Parameters
    ----------
    files : mapping of str to bytes
        File name (no directories) to contents: sources and headers.
    c_files : sequence of str
        The names among ``files`` to compile and link.
    name : str
        Base name of the library; a C identifier.
    directory : Path
        Cache directory (created if missing).
    compiler : str, optional
        Compiler command (default ``"gcc"``).
    extra_flags : sequence of str, optional
        Flags appended after :data:`BASE_FLAGS`.
    include_dirs : sequence of Path, optional
        Further ``-I`` directories, searched after the project's own.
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
    if not _C_NAME.match(name):
        raise ClgpError("name", f"must be a C identifier, got {name!r}")
    cc = require_compiler(compiler)
    flags = list(BASE_FLAGS) + [str(f) for f in extra_flags]
    blob = b"".join(k.encode() + b"\0" + files[k] + b"\0" for k in sorted(files))
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CompileError(f"cannot create the library cache {directory} ({exc.strerror or exc}); "
                           "set CLGP_CACHE_DIR to a writable directory") from None
    lib = directory / f"{name}_{library_key(blob, cc, flags)}.so"
    if lib.exists() and not rebuild:
        return lib
    try:
        with tempfile.TemporaryDirectory(prefix=f".{name}-", dir=directory) as private:
            src = Path(private)
            for fname, data in files.items():
                (src / fname).write_bytes(data)
            tmp = src / "out.so"
            includes = [f"-I{d}" for d in (src, *include_dirs)]
            objects = _compile_objects(cc, [*flags, *includes], [src / c for c in c_files], name)
            _run_compiler([cc, *flags, *[str(o) for o in objects], "-o", str(tmp), "-lm"], name)
            os.replace(tmp, lib)  # atomic: a concurrent reader sees no half-written library
    except OSError as exc:  # disk full, a file-size limit, an unwritable cache: one line, no traceback
        raise CompileError(f"cannot build {name} in the library cache {directory} ({exc.strerror or exc}); "
                           "free space or set CLGP_CACHE_DIR to a writable directory") from None
    return lib


def _run_compiler(cmd: list[str], name: str) -> None:
    """Run one compiler command; a failure is a CompileError with its stderr."""
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise CompileError(f"compiling {name} failed ({' '.join(cmd)})", proc.stderr)


def _compile_objects(cc: str, flags: Sequence[str], sources: Sequence[Path], name: str) -> list[Path]:
    """Compile each source to an object file next to it, up to one compiler per core at once.

    The largest source starts first (the generated Functions dominate), so on two cores the
    runtime's own files compile beside it. The objects are what one ``cc a.c b.c`` would
    produce (gcc compiles each file on its own either way); only the wall time changes. A
    failure, or an interrupt, kills the compilers still running.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    pending = sorted(sources, key=lambda c: c.stat().st_size, reverse=True)
    running: list[tuple[subprocess.Popen[bytes], list[str], Path]] = []
    try:
        while pending or running:
            while pending and len(running) < max(1, cores):
                c = pending.pop(0)
                cmd = [cc, *flags, "-c", str(c), "-o", str(c.with_suffix(".o"))]
                with c.with_suffix(".err").open("wb") as err:  # a file: a long error log cannot block the compiler
                    running.append((subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err), cmd, c))
            done = [r for r in running if r[0].poll() is not None]
            if not done:
                time.sleep(0.005)
            for r in done:
                running.remove(r)
                if r[0].returncode != 0:
                    raise CompileError(f"compiling {name} failed ({' '.join(r[1])})",
                                       r[2].with_suffix(".err").read_text(errors="replace"))
    finally:
        for proc, _, _ in running:
            proc.kill()
            proc.wait()
    return [c.with_suffix(".o") for c in sources]
