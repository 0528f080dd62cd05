"""The C compiler as the runtime and the generated projects use it: find it, key, build (a leaf module).

:func:`compile_sources` compiles a small C project (sources and headers given as bytes) to a
shared library named by a hash of every file, the compiler's identity, the flags and the CasADi
version (:func:`library_key`): an unchanged project reuses its library, any change gives a new
file name, so a stale library is never loaded. The files are written to a private directory,
each source compiled there on its own (up to one compiler per core), then linked to a private
file that is renamed into place atomically: a concurrent reader never sees half a library, and
concurrent builds of the same name cannot compile each other's source.
"""
from __future__ import annotations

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

from clgp_casadi.cpus import usable_cpus
from clgp_casadi.errors import ClgpError, CompileError

__all__ = ["BASE_FLAGS", "C_IDENTIFIER", "compile_sources", "compiler_identity", "default_cache_dir", "find_compiler",
           "library_key", "require_compiler"]

#: Flags every build uses: strict ISO C99, all warnings as errors (as CasADi's own tests).
#: ``-Wno-unused-parameter`` is the one exception, and needed: CasADi's generated
#: functions share one signature ``(arg, res, iw, w, mem)`` and leave some of it unused.
#: ``-fno-semantic-interposition`` lets gcc inline and call CasADi's static helpers
#: (``casadi_sq``, ...) directly inside the ``-fPIC`` library instead of through the PLT.
BASE_FLAGS: tuple[str, ...] = ("-O3", "-fPIC", "-fno-semantic-interposition", "-shared", "-std=c99",
                               "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wno-unused-parameter")
#: A C identifier (library, file and function names).
C_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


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


def default_cache_dir() -> Path:
    """Library cache: ``$CLGP_CACHE_DIR``, else ``$XDG_CACHE_HOME/clgp_casadi`` (~/.cache)."""
    if os.environ.get("CLGP_CACHE_DIR"):
        return Path(os.environ["CLGP_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "clgp_casadi"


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
    if not C_IDENTIFIER.match(name):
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
    cores = usable_cpus()
    pending = sorted(sources, key=lambda c: c.stat().st_size, reverse=True)
    running: list[tuple[subprocess.Popen[bytes], list[str], Path]] = []
    try:
        while pending or running:
            while pending and len(running) < cores:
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
