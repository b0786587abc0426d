"""One-line errors of the ``tv`` command: bad input → exit status 2 and one line on stderr.

Every subcommand reports a bad flag, a missing or unreadable file, a file of the wrong type, a
truncated file or a checkpoint that does not fit the same way: ``tv COMMAND: INPUT: what is
wrong``, no traceback (``tv --verbose`` shows it). The pieces:

- :class:`CliError`: raised by the commands (and by :class:`Parser` for argparse's own errors)
  with the finished one-line message;
- :func:`reading`: ``with reading(path): ...`` turns the errors a library raises on a bad input
  file (:func:`library_errors`) into a :class:`CliError` naming that file;
- :func:`describe`: the one-line text of such a library error; `tv_bringup.cli.main` uses it
  for an error no command caught, so none of them ends in a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pickle
import sys
import zipfile
from collections.abc import Iterator

EXIT_BAD_INPUT = 2
MAX_LINE = 400  # characters of a message shown (a library text can be pages long)


class CliError(Exception):
    """Bad input; ``str(exc)`` is the one line to show (naming the input), ``prog`` the command
    that reports it (``tv bag info``; None: the running command)."""

    def __init__(self, message: str, prog: str | None = None) -> None:
        super().__init__(message)
        self.prog = prog


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (a :class:`CliError`), not argparse's
    usage block; subparsers are of the same class."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise CliError(f"{message} (see '{self.prog} --help')", prog=self.prog)


def one_line(text: object) -> str:
    """``text`` on one line (whitespace runs collapsed), at most `MAX_LINE` characters."""
    line = " ".join(str(text).split())
    return line if len(line) <= MAX_LINE else line[: MAX_LINE - 1] + "…"


def library_errors() -> tuple[type[BaseException], ...]:
    """The exception types that mean a bad input file (not a bug) for the libraries the tv
    commands read files with; only modules already imported are looked at (no import cost)."""
    types: list[type[BaseException]] = [OSError, json.JSONDecodeError, UnicodeDecodeError,
                                         pickle.UnpicklingError, zipfile.BadZipFile, EOFError]
    for module, names in (("mcap.exceptions", ("McapError",)),
                          ("yaml", ("YAMLError",)),
                          ("tv_rl_tuner.rl.checkpoint", ("CheckpointError",)),
                          ("tv_rl_tuner.tuners", ("GAResultError",)),
                          ("tv_rl_tuner.rl.numpy_actor", ("PolicyFileError",)),
                          ("tv_bag.reader", ("RecordingError",))):
        mod = sys.modules.get(module)
        types += [getattr(mod, n) for n in names if mod is not None and hasattr(mod, n)]
    return tuple(types)


def describe(exc: BaseException) -> str:
    """What a library error says about the input, in one line (without the input's name unless
    the error carries it, as an OSError does)."""
    name = type(exc).__name__
    module = type(exc).__module__
    if isinstance(exc, OSError):
        where = exc.filename if exc.filename is not None else ""
        what = exc.strerror or str(exc)
        if isinstance(exc, IsADirectoryError):
            what = "is a directory, not a file"
        elif isinstance(exc, NotADirectoryError):
            what = "a part of the path is a file, not a directory"
        return one_line(f"{where}: {what}" if where else what)
    if module.startswith("mcap"):
        if name == "InvalidMagic":
            return "not an MCAP file (it does not start with the MCAP magic bytes)"
        if name in ("EndOfFile", "RecordLengthLimitExceeded"):  # a cut-off recording
            from tv_bag.reader import NO_SUMMARY

            return NO_SUMMARY
        return one_line(f"unreadable MCAP file: {exc}")
    if isinstance(exc, pickle.UnpicklingError | EOFError):
        return one_line(f"not a tv checkpoint: {str(exc).splitlines()[0] if str(exc) else name}")
    if isinstance(exc, json.JSONDecodeError):
        return one_line(f"not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})")
    if module.startswith("yaml"):
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or name
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        return one_line(f"not valid YAML: {problem}{at}")
    if isinstance(exc, UnicodeDecodeError):
        return "not a text file (it is not UTF-8)"
    if isinstance(exc, zipfile.BadZipFile):
        return one_line(f"not a .npz/zip archive: {exc}")
    return one_line(str(exc) or name)


@contextlib.contextmanager
def reading(path: str | os.PathLike[str], what: str = "") -> Iterator[None]:
    """Inside the block, a library error about the input ``path`` becomes a :class:`CliError`
    ``"PATH: what is wrong"`` (``what``: e.g. ``--policy``, named before the path)."""
    try:
        yield
    except CliError:
        raise
    except library_errors() as exc:
        text = describe(exc)
        name = str(path)
        prefix = f"{what} {name}" if what else name
        if text.startswith(name) or name in text:
            prefix = what
        raise CliError(f"{prefix}: {text}" if prefix else text) from exc
