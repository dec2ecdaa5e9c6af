"""Output paths checked before any work starts, and default names that stay where they are put.

A command that writes results checks its output paths first (:func:`check_new_folder`,
:func:`check_new_file`), so a bad ``--out`` or ``--export`` is a one-line
:class:`~fleet.errors.OutputError` before a simulation or a search runs, not a traceback after
it. :func:`safe_name` turns free text (a scenario's name) into one harmless path component for
default folder names, so ``name: ../../x`` cannot write outside the working folder.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from fleet.errors import OutputError

__all__ = ["check_new_folder", "check_new_file", "safe_name"]

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def safe_name(text: str, longest: int = 60) -> str:
    """``text`` as one path component: letters, digits, ``.``, ``_`` and ``-`` only, no leading
    dot, at most ``longest`` characters (``"scenario"`` if nothing is left).

    Examples
    --------
    >>> safe_name("../../etc/x"), safe_name("peak hour"), safe_name("..")
    ('etc_x', 'peak_hour', 'scenario')
    """
    name = _UNSAFE.sub("_", text).strip("._-")[:longest].rstrip("._-")
    return name or "scenario"


def _show(path: Path) -> str:
    """A path for a message: as given, cut after 120 characters."""
    text = str(path)
    return text if len(text) <= 120 else text[:120] + "..."


def _writable_folder(folder: Path, option: str, path: Path) -> None:
    if not folder.is_dir():
        raise OutputError(f"{option} {_show(path)}: {_show(folder)} is "
                          "not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {_show(path)}: cannot write in "
                          f"{_show(folder)} (permission denied)")


def _exists(path: Path, option: str) -> bool:
    try:
        return path.exists()
    except OSError as exc:  # e.g. no permission to look inside a parent
        raise OutputError(f"{option} {_show(path)}: {exc.strerror}") from exc


def check_new_folder(path: Path, option: str = "--out") -> None:
    """``path`` is a folder that can be created: it does not exist, and the nearest existing
    folder above it (missing ones are created) is a folder one may write in.

    Raises
    ------
    OutputError
        ``path`` exists (a folder or a file), a parent is a file, or the parent is read-only.
    """
    if _exists(path, option):
        kind = "folder" if path.is_dir() else "file"
        raise OutputError(f"{option} {_show(path)}: a {kind} of that name already "
                          "exists")
    above = path.parent
    while not _exists(above, option) and above != above.parent:
        above = above.parent
    _writable_folder(above, option, path)


def check_new_file(path: Path, option: str) -> None:
    """``path`` can be written: its folder exists and is writable, and it is not a folder (an
    existing file is replaced).

    Raises
    ------
    OutputError
        The folder is missing, is a file or is read-only, or ``path`` is a folder.
    """
    if _exists(path, option) and path.is_dir():
        raise OutputError(f"{option} {_show(path)}: is a folder, not a file")
    folder = path.parent
    if not _exists(folder, option):
        raise OutputError(f"{option} {_show(path)}: the folder "
                          f"{_show(folder)} does not exist")
    _writable_folder(folder, option, path)
