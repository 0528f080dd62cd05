"""The output directory of ``clgp codegen``: locked, atomic, never overwriting a user's file.

Writing a generated set of files into ``--out`` happens under an exclusive ``flock`` on
``DIR/.clgp-codegen.lock``, so two concurrent runs into one directory are serialized and
each leaves a consistent set (never ``.c`` from one run and ``sizes.h`` from the other).
Each file is written to a private temporary file and renamed into place (atomic on POSIX).

``DIR/.clgp-codegen.json``, the manifest, records every file codegen wrote with its sha256.
A file about to be replaced must be one of them, unchanged since; anything else -- a
user's ``README.md``, ``Makefile`` or ``main.c``, or a generated file edited since -- is
refused with one :class:`~clgp_casadi.errors.ClgpError` unless ``force=True``.
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from clgp_casadi.errors import ClgpError
from clgp_casadi.safe_output import atomic_write

MANIFEST = ".clgp-codegen.json"
LOCK = ".clgp-codegen.lock"
#: The generated files' sha256 in ``sha256sum -c`` format: ``make`` refuses hand-edited files.
CHECKSUMS = ".clgp-codegen.sha256"


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@contextmanager
def locked(directory: Path) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``directory`` (``flock``; a no-op without fcntl).

    The lock file is ``directory/.clgp-codegen.lock``; ``directory`` is created if missing.

    Parameters
    ----------
    directory : Path
        The output directory.

    Yields
    ------
    None
        While the lock is held; it is released on exit.
    """
    directory.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - non-POSIX
        yield
        return
    with open(directory / LOCK, "a+b") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def read_manifest(directory: Path) -> dict[str, str]:
    """``{file name: sha256}`` of the files codegen wrote into ``directory`` ({} if none).

    Parameters
    ----------
    directory : Path
        The output directory holding ``.clgp-codegen.json``.

    Returns
    -------
    dict of str to str
        The manifest's ``files`` entry; {} if it is missing, unreadable or malformed.
    """
    try:
        data = json.loads((Path(directory) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    files = data.get("files", {}) if isinstance(data, dict) else {}
    return {str(k): str(v) for k, v in files.items()} if isinstance(files, dict) else {}


def _write(path: Path, data: bytes) -> None:
    """``data`` into ``path`` atomically (:func:`clgp_casadi.safe_output.atomic_write`: a failed
    write is one line naming ``out`` and leaves the old file)."""
    atomic_write(path, lambda tmp: tmp.write_bytes(data), "out")


def foreign_files(directory: Path, names: list[str], manifest: Mapping[str, str]) -> list[str]:
    """Those of ``names`` that exist in ``directory`` but were not written by codegen as they are.

    Parameters
    ----------
    directory : Path
        The output directory.
    names : list of str
        File names about to be written.
    manifest : mapping of str to str
        ``{file name: sha256}`` from :func:`read_manifest`.

    Returns
    -------
    list of str
        The names that exist and are not in the manifest, are not regular files, or whose
        sha256 differs from the manifest's.
    """
    bad = []
    for name in names:
        path = directory / name
        if path.exists() and (name not in manifest or not path.is_file()
                              or _sha256(path.read_bytes()) != manifest[name]):
            bad.append(name)
    return bad


def write_files(directory: Path, files: Mapping[str, bytes], *, force: bool = False) -> None:
    """Write ``files`` (name -> bytes) into ``directory``; call under :func:`locked`.

    Refuses (one ClgpError naming ``out``) if one of them would replace a file codegen did
    not write, unless ``force``. Updates the manifest after the files are in place.

    Parameters
    ----------
    directory : Path
        The output directory.
    files : mapping of str to bytes
        File name to content.
    force : bool, optional
        Overwrite foreign or edited files (default False).

    Raises
    ------
    ClgpError
        If, without ``force``, a file would replace one that :func:`foreign_files` reports.
    """
    directory = Path(directory)
    manifest = read_manifest(directory)
    if not force:
        bad = foreign_files(directory, sorted(files), manifest)
        if bad:
            raise ClgpError("out", f"{directory} holds {', '.join(bad)} not written by clgp codegen "
                            "(or edited since); pass --force (force=True) to overwrite")
    for name, data in files.items():
        _write(directory / name, data)
        manifest[name] = _sha256(data)
    _write_manifest(directory, manifest)


#: The files of one plant's project named after it (``{plant}{suffix}``); the rest are shared.
PLANT_FILES: tuple[str, ...] = ("_controller.c", "_controller.h", "_controller_sizes.h", "_plant.c", "_plant.h",
                                "_controller.fmu", "_plant.fmu")


def claim(directory: Path, plant: str, *, force: bool = False) -> None:
    """Make ``directory`` the project of ``plant``; call under :func:`locked`, before :func:`write_files`.

    A directory holds one generated project (``Makefile``, ``main.c``, ``README.md``, the
    config header, ``clgp_run.json`` and the runtime files are shared names). If the manifest
    records another plant's project (a ``{other}_controller.c``), this refuses with one
    ClgpError naming it, unless ``force``: then that plant's generated files (unedited since)
    are removed, so the directory is one consistent project again.

    Parameters
    ----------
    directory : Path
        The output directory.
    plant : str
        The plant about to be generated.
    force : bool, optional
        Replace another plant's project (default False: refuse).

    Raises
    ------
    ClgpError
        ``out``, if another plant's project is there and not ``force``.
    """
    manifest = read_manifest(directory)
    others = sorted({n[:-len("_controller.c")] for n in manifest if n.endswith("_controller.c")} - {plant})
    if not others:
        return
    if not force:
        raise ClgpError("out", f"{directory} holds the generated project of {', '.join(others)} (Makefile, main.c, "
                        f"README.md, the learner's files are shared): generate {plant} into its own directory, "
                        "or pass --force (force=True) to replace it")
    for other in others:
        for name in (other + suffix for suffix in PLANT_FILES):
            if name in manifest and not foreign_files(directory, [name], manifest):
                (directory / name).unlink(missing_ok=True)
                del manifest[name]
    _write_manifest(directory, manifest)


def _write_manifest(directory: Path, manifest: Mapping[str, str]) -> None:
    """The manifest and the checksums ``make`` checks, from ``manifest``."""
    _write(directory / MANIFEST, (json.dumps({"files": dict(sorted(manifest.items()))},
                                             indent=1) + "\n").encode())
    # the same hashes for the build (`make check`, run before every target): sha256sum's format
    lines = "".join(f"{digest}  {name}\n" for name, digest in sorted(manifest.items()))
    _write(directory / CHECKSUMS, lines.encode())
