"""Shared pieces of the ``clgp`` subcommands: the one-line-error parser, exit codes, JSON output,
the check of every output path before anything is computed, the stdout guard for a closed
pipe, and the CLI wording of the API's warnings."""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import sys
import tempfile
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, TextIO

from clgp_casadi.errors import ClgpError
from clgp_casadi.safe_output import atomic_write_text, check_distinct, check_writable_target

__all__ = ["EXIT_DIVERGED", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_USAGE", "PLOT_SUFFIXES", "Parser",
           "check_distinct", "check_output_dir", "check_output_file", "json_safe", "write_json"]

#: Exit status of ``clgp``: 0 success; 1 a verification that failed, a campaign run that failed
#: or a compiler error; 2 bad arguments or an invalid plant; 3 a simulation that diverged;
#: 130 interrupted (Ctrl-C).
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130
#: 128 + SIGPIPE: stdout was closed early (``clgp models | head -1``), as a Unix tool killed
#: by SIGPIPE reports; the files asked for (``--json``, ``--plot``, ...) are still written.
EXIT_CLOSED_PIPE = 141
#: Formats ``--plot`` writes (matplotlib picks the format from the suffix).
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".eps", ".ps", ".jpg", ".jpeg", ".tif", ".tiff", ".webp")
#: A value that argparse would read as an option but is a number (list): -2,-3 / -1+2j / -.5 / -inf.
_NEGATIVE_VALUE = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit status 2, and reads
    ``--poles -2,-3,-4`` (a value with a leading minus) as ``--poles=-2,-3,-4``."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print ``prog: error: message`` on stderr and exit with status 2.

        Parameters
        ----------
        message : str
            The usage error.

        Raises
        ------
        SystemExit
            Always, with status ``EXIT_USAGE`` (2).
        """
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")

    def parse_known_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                         namespace: argparse.Namespace | None = None) -> tuple[argparse.Namespace, list[str]]:
        """``argparse.ArgumentParser.parse_known_args`` after :func:`join_negative_values`.

        Parameters
        ----------
        args : Sequence[str] or None, optional
            The arguments; ``None`` reads ``sys.argv[1:]``.
        namespace : argparse.Namespace or None, optional
            Namespace to fill.

        Returns
        -------
        tuple[argparse.Namespace, list[str]]
            The parsed options and the unrecognised arguments.
        """
        argv = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(join_negative_values(self._actions, argv), namespace)


def join_negative_values(actions: Iterable[argparse.Action], argv: list[str]) -> list[str]:
    """``["--gains", "-1,2"]`` -> ``["--gains=-1,2"]`` for options that take one value.

    Only a value that looks like a negative number (``-2``, ``-.5``, ``-inf``, ``-nan``,
    ``-1+2j``) is joined; nothing after ``--`` is touched.

    Parameters
    ----------
    actions : Iterable[argparse.Action]
        The parser's actions; options with ``nargs=None`` take one value.
    argv : list[str]
        The arguments.

    Returns
    -------
    list[str]
        The arguments with such option/value pairs joined by ``=``.
    """
    takes_value = {s for a in actions if a.option_strings and a.nargs is None for s in a.option_strings}
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == "--":
            out += argv[i:]
            break
        if a in takes_value and i + 1 < len(argv) and _NEGATIVE_VALUE.match(argv[i + 1]):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (JSON has no NaN).

    Parameters
    ----------
    value : Any
        A float, or a dict / list / tuple of them (nested); other values pass unchanged.

    Returns
    -------
    Any
        The same structure (tuples become lists) with NaN and +-inf as ``None``.
    """
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def write_json(path: str | None, data: dict[str, Any]) -> None:
    """Write ``data`` as JSON (non-finite numbers as null) to ``path`` if given, atomically.

    :func:`~clgp_casadi.safe_output.atomic_write_text`: a failed write keeps the old file.

    Parameters
    ----------
    path : str or None
        Output file; its parent directories are created. ``None`` or ``""`` writes nothing.
    data : dict[str, Any]
        The JSON object (indented by 2, newline-terminated).

    Raises
    ------
    ClgpError
        Naming ``--json``, if the file cannot be written (the old one is kept).
    """
    if path:
        atomic_write_text(path, json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n", "--json")


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_can_create_under(option: str, target: Path) -> None:
    """The missing part of ``target`` can be created: its nearest existing ancestor is a
    directory in which a (removed at once) probe directory can be made."""
    anc = _nearest_existing(target.parent if not target.exists() else target)
    if not anc.is_dir():
        raise ClgpError(option, f"cannot write {target}: {anc} is a file, not a directory")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".clgp-probe-", dir=anc))
    except OSError as exc:
        raise ClgpError(option, f"cannot write {target}: {anc} is not writable ({exc.strerror})") from None


def check_output_file(option: str, path: str | None, suffixes: Sequence[str] | None = None,
                      inputs: Iterable[str | None] = ()) -> None:
    """Raise a :class:`ClgpError` naming ``option`` unless ``path`` can be written as a file.

    Checked before anything is computed, so a bad path never loses a result: not an existing
    directory, a known suffix (``--plot``), a writable location, and nothing that must not be
    overwritten (:func:`~clgp_casadi.safe_output.check_writable_target`: an input of the
    command, the installed package, a dangling link or a link loop).

    Parameters
    ----------
    option : str
        The option name, for the error message (``"--json"``).
    path : str or None
        The output file; ``None`` or ``""`` is not checked.
    suffixes : Sequence[str] or None, optional
        Allowed lower-case suffixes (e.g. ``PLOT_SUFFIXES``); ``None`` allows any.
    inputs : Iterable[str or None], optional
        Files the command reads (the plant file): never overwritten.

    Raises
    ------
    ClgpError
        If ``path`` is a directory (or ends in a separator), has a suffix not in ``suffixes``,
        exists without write permission, cannot be created under its nearest existing
        ancestor, or is refused by :func:`~clgp_casadi.safe_output.check_writable_target`.
    """
    if path is None:
        return
    if not path.strip():
        raise ClgpError(option, "must be a file name, got an empty string")
    p = check_writable_target(option, path, inputs)
    if p.is_dir() or path.endswith(os.sep):
        raise ClgpError(option, f"{path} is a directory; give a file name")
    if p.exists() and not p.is_file():
        raise ClgpError(option, f"{path} is not a regular file (a device or a pipe); give a file name")
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise ClgpError(option, f"{path} must end in one of {', '.join(suffixes)}")
    if p.exists():
        if not os.access(p, os.W_OK):
            raise ClgpError(option, f"cannot write {path}: permission denied")
        return
    _check_can_create_under(option, p)


def check_output_dir(option: str, path: str | None, inputs: Iterable[str | None] = ()) -> None:
    """Raise a :class:`ClgpError` naming ``option`` unless ``path`` is (or can be made) a writable directory.

    Nothing is written into the installed package, through a dangling link or a link loop, or
    over an input of the command (:func:`~clgp_casadi.safe_output.check_writable_target`).

    Parameters
    ----------
    option : str
        The option name, for the error message (``"--out"``).
    path : str or None
        The output directory; ``None`` is not checked.
    inputs : Iterable[str or None], optional
        Files the command reads.

    Raises
    ------
    ClgpError
        If ``path`` is empty, an existing file, an existing directory that cannot be written,
        cannot be created under its nearest existing ancestor, or is refused by
        :func:`~clgp_casadi.safe_output.check_writable_target`.
    """
    if path is None:
        return
    if not path.strip():
        raise ClgpError(option, "must be a directory name, got an empty string (use . for the current directory)")
    p = check_writable_target(option, path, inputs)
    if p.exists() and not p.is_dir():
        raise ClgpError(option, f"{path} is a file, not a directory")
    if p.is_dir():
        try:
            os.rmdir(tempfile.mkdtemp(prefix=".clgp-probe-", dir=p))
        except OSError as exc:
            raise ClgpError(option, f"cannot write into {path} ({exc.strerror})") from None
        return
    _check_can_create_under(option, p)


class ClosedPipeGuard:
    """A stdout that survives its reader leaving (``clgp models | head -1``).

    The first ``BrokenPipeError`` points the file descriptor at ``os.devnull`` (so neither a
    later print nor the interpreter's final flush raises again) and sets :attr:`closed_pipe`;
    the command runs to its end, writing its files, and ``main`` exits with
    :data:`EXIT_CLOSED_PIPE`, without a traceback.

    Parameters
    ----------
    stream : TextIO
        The stdout to guard.
    """

    def __init__(self, stream: TextIO) -> None:
        self.stream, self.closed_pipe = stream, False

    def write(self, text: str) -> int:
        """``stream.write(text)``; after the pipe closed, nothing (the length is returned).

        Parameters
        ----------
        text : str
            The text.

        Returns
        -------
        int
            ``len(text)``.
        """
        if not self.closed_pipe:
            try:
                self.stream.write(text)
            except BrokenPipeError:
                self._reader_left()
        return len(text)

    def flush(self) -> None:
        """``stream.flush()``; a closed pipe is noted, not raised."""
        if not self.closed_pipe:
            try:
                self.stream.flush()
            except BrokenPipeError:
                self._reader_left()

    def _reader_left(self) -> None:
        self.closed_pipe = True
        with contextlib.suppress(OSError, ValueError, AttributeError):  # not a real file: nothing to redirect
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, self.stream.fileno())
            os.close(null)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


#: API words of the warnings (always in backticks) -> the option of ``clgp`` that sets the same.
CLI_WORDS = {
    "`design_reference`": "`--reference auto`",
    "`LawSettings.gamma`": "`--gamma`",
    "`cl_step='implicit'`": "`--cl-step implicit`",
    "`ActuatorSettings.u_max`": "`--u-max`",
    "`ActuatorSettings.rate_max`": "`--rate-max`",
}


def cli_wording(message: str) -> str:
    """A warning of the API in the command line's words: each :data:`CLI_WORDS` term replaced.

    The API words its warnings for Python callers (``LawSettings.gamma``, ``design_reference``);
    the command line shows the flag that sets the same (``--gamma``, ``--reference auto``).

    Parameters
    ----------
    message : str
        The warning as the API issues it.

    Returns
    -------
    str
        The message with every API term that has a ``clgp`` option replaced by the option.
    """
    for api, flag in CLI_WORDS.items():
        message = message.replace(api, flag)
    return message


def shown_warnings(caught: Iterable[warnings.WarningMessage]) -> list[str]:
    """Print each caught warning once, in order, as ``clgp: warning: ...`` on stderr (CLI words).

    Parameters
    ----------
    caught : Iterable[warnings.WarningMessage]
        From ``warnings.catch_warnings(record=True)``.

    Returns
    -------
    list[str]
        The texts printed (:func:`cli_wording`), for the ``"warnings"`` key of the JSON.
    """
    shown = list(dict.fromkeys(cli_wording(str(w.message)) for w in caught))
    for text in shown:
        print(f"clgp: warning: {text}", file=sys.stderr)
    return shown
