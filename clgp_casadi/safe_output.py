"""Outputs that never destroy inputs or results: protected paths and atomic writes.

Every file the package writes for a user (JSON, figures, campaign tables) goes through
:func:`atomic_write`: the content is written to a temporary file in the target's own
directory and moved over the target with ``os.replace`` (atomic on POSIX), so a failed
write (disk full, a file-size limit, a directory that appeared in the way) leaves the old
file as it was and raises one :class:`~clgp_casadi.errors.ClgpError`.  A symbolic link
is written through: its target is replaced and the link stays.

:func:`check_writable_target` refuses, before any work, a path that would overwrite an
input of the command (the plant file, the campaign file), a file of the installed package
(its own directory and the bundled models), a dangling link or a link loop.
"""
from __future__ import annotations

import errno
import os
import stat
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from clgp_casadi.errors import ClgpError


def protected_roots() -> tuple[Path, ...]:
    """The installed package's directories: ``clgp_casadi/`` and the bundled models.

    Returns
    -------
    tuple of Path
        Resolved directories no output may be written into.
    """
    from clgp_casadi.loading import models_directory

    return tuple(dict.fromkeys((Path(__file__).resolve().parent, models_directory().resolve())))


def resolve_link(option: str, path: str | Path) -> Path:
    """``path`` with every symbolic link followed, or a :class:`ClgpError` for a loop or a dangling link.

    Parameters
    ----------
    option : str
        The option, for the error message.
    path : str or Path
        The path as given (it need not exist, but if it is a link, its target must).

    Returns
    -------
    Path
        The absolute path the data would go to.

    Raises
    ------
    ClgpError
        If ``path`` (or a directory on the way) is a symbolic-link loop, or ``path`` is a link
        whose target does not exist.
    """
    p = Path(path)
    try:
        real = Path(os.path.realpath(p, strict=True))
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ClgpError(option, f"{path} is a symbolic-link loop") from None
        for q in (p, *p.parents):
            if q.is_symlink() and not q.exists():
                raise ClgpError(option, f"{path}: {q} is a dangling symbolic link (to {os.readlink(q)}); remove "
                                "it or give another path") from None
        return Path(os.path.realpath(p))  # not there yet: created by the write
    return real


def check_writable_target(option: str, path: str | Path, inputs: Iterable[str | Path | None] = ()) -> Path:
    """Raise a :class:`ClgpError` if writing ``path`` would destroy an input or the package.

    Parameters
    ----------
    option : str
        The option, for the error message (``"--json"``).
    path : str or Path
        The output file or directory.
    inputs : iterable of str, Path or None
        Files the command reads (plant file, campaign file); ``None`` entries and names that
        are not existing files (a bundled model name) are skipped.

    Returns
    -------
    Path
        The resolved target (:func:`resolve_link`).

    Raises
    ------
    ClgpError
        If ``path`` is an input of the command, lies in the installed package (its own
        directory or the bundled models), is a symbolic-link loop or a dangling link.
    """
    target = resolve_link(option, path)
    for inp in inputs:
        if inp is None or not Path(inp).is_file():
            continue
        if target == Path(os.path.realpath(inp)):
            raise ClgpError(option, f"{path} is an input of this command ({inp}); refusing to overwrite it")
    for root in protected_roots():
        if target == root or root in target.parents:
            raise ClgpError(option, f"{path} is inside the installed package ({root}); refusing to write there")
    return target


def check_distinct(outputs: dict[str, str | Path | None]) -> None:
    """Raise a :class:`ClgpError` if two outputs of one command are the same file.

    Parameters
    ----------
    outputs : dict of str to (str, Path or None)
        Option -> path (``None`` or ``""``: not given).

    Raises
    ------
    ClgpError
        Naming both options, if two of them resolve to the same path (the second would
        replace the first).
    """
    seen: dict[Path, str] = {}
    for option, path in outputs.items():
        if not path:
            continue
        target = resolve_link(option, path)
        if target in seen:
            raise ClgpError(option, f"{path} is also the {seen[target]} output; give two different files")
        seen[target] = option


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, write: Callable[[Path], object], field: str = "output") -> Path:
    """Write a file through ``write(tmp)`` and move it over ``path`` in one ``os.replace``.

    The temporary file is in the target's directory (same file system, so the rename is
    atomic) and keeps the target's suffix (matplotlib picks the format from it); it takes the
    old file's permissions, or ``0o666 & ~umask`` for a new file.  A symbolic link at ``path``
    is followed: its target is replaced, the link stays.

    Parameters
    ----------
    path : str or Path
        The output file; its parent directories are created.
    write : callable
        ``write(tmp)`` writes the whole content to the path ``tmp``.
    field : str, optional
        Names the output in the error message (``"--json"``).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ClgpError
        If the file cannot be written (no space, a size limit, permissions, a directory in
        the way); the old file, if any, is left unchanged and no temporary file remains.
    """
    target = resolve_link(field, path)
    tmp: Path | None = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=target.parent)
        os.close(fd)
        tmp = Path(name)
        try:
            mode = stat.S_IMODE(target.stat().st_mode)
        except OSError:
            mode = 0o666 & ~_umask()
        os.chmod(tmp, mode)
        write(tmp)
        os.replace(tmp, target)
        tmp = None
    except OSError as exc:
        kept = "the old file is kept" if target.exists() else "nothing was written"
        raise ClgpError(field, f"cannot write {path}: {exc.strerror or exc}; {kept}") from None
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
    return Path(path)


def atomic_write_text(path: str | Path, text: str, field: str = "output") -> Path:
    """:func:`atomic_write` of ``text`` (UTF-8).

    Parameters
    ----------
    path : str or Path
        The output file.
    text : str
        Its whole content.
    field : str, optional
        Names the output in the error message.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ClgpError
        As :func:`atomic_write`.
    """
    def write(tmp: Path) -> None:
        with tmp.open("w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())

    return atomic_write(path, write, field)
