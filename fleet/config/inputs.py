"""Reading inputs safely: bounded file reads, strict decoding, values shortened for messages.

Every file fleet reads (scenario YAML, MovingAI ``.map`` and ``.scen``) goes through
:func:`read_text`: at most :data:`MAX_INPUT_BYTES` bytes of UTF-8 text (a UTF-8 byte order mark
is allowed); a larger, binary, UTF-16 or otherwise undecodable file is a one-line
:class:`~fleet.errors.ScenarioError` that names the file and the offset, never its contents.

Messages quote a bad value through :func:`shorten`, which builds the text of a value piece by
piece and stops after a short prefix: a huge value, or one that YAML aliases share many times
over, costs no more than the prefix shown.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path

from fleet.errors import ScenarioError

__all__ = ["MAX_INPUT_BYTES", "MAX_SCENARIO_BYTES", "MAX_ROBOTS", "MAX_TIME", "read_text", "shorten"]

MAX_INPUT_BYTES = 16 * 2**20
"""The largest input file read (16 MiB: the largest MovingAI maps are a few MiB)."""
MAX_SCENARIO_BYTES = 2**20
"""The largest scenario YAML file (1 MiB; scenarios are a few KiB, bulk data is in .map and
.scen files): a YAML parser in Python takes seconds a MiB."""

MAX_ROBOTS = 10_000
"""The most robots a scenario's tasks or a world's fleet may have."""
MAX_TIME = 1e9
"""The latest time (in time units) an input may name: a horizon, a batch, an event."""

_SHORT = 40
_DEPTH = 8
_BIG_INT_BITS = 256


def read_text(path: str | Path, what: str, limit: int = MAX_INPUT_BYTES) -> str:
    """The text of ``path``, checked before it is decoded.

    Parameters
    ----------
    path
        The file.
    what
        What the file is, for messages (``"scenario"``, ``"map file"``).
    limit
        The largest size in bytes.

    Raises
    ------
    ScenarioError
        The file cannot be read, is larger than ``limit``, holds a NUL byte
        (binary, or UTF-16 without a byte order mark), starts with a UTF-16 byte order mark or
        is not valid UTF-8.
    """
    p = Path(path)
    try:
        with p.open("rb") as f:
            data = f.read(limit + 1)  # bounded even for /dev/zero or a growing file
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read {what} ({exc.strerror or type(exc).__name__})") from exc
    if len(data) > limit:
        raise ScenarioError(f"{p}: {what} is larger than {limit / 2**20:g} MiB")
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ScenarioError(f"{p}: {what} is UTF-16 text; save it as UTF-8")
    nul = data.find(b"\0")
    if nul >= 0:
        raise ScenarioError(f"{p}: {what} is not text (a NUL byte at offset {nul}: binary or "
                            "UTF-16); expected UTF-8")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{p}: {what} is not UTF-8 text (byte 0x{data[exc.start]:02x} at "
                            f"offset {exc.start})") from exc


def shorten(value: object, limit: int = _SHORT) -> str:
    """``repr(value)`` cut to ``limit`` characters (``...`` marks the cut).

    The text is produced lazily, so only about ``limit`` characters of it are ever built, and
    nesting deeper than a few levels (or a recursive value) shows as ``...``.

    Examples
    --------
    >>> shorten("x")
    "'x'"
    >>> shorten(["ab"] * 10**6, limit=20)
    "['ab', 'ab', 'ab', '..."
    >>> shorten(10**1000)
    '<an integer of 1001 digits>'
    """
    parts: list[str] = []
    size = 0
    for tok in _tokens(value, 0, limit):
        parts.append(tok)
        size += len(tok)
        if size > limit:
            return "".join(parts)[:limit] + "..."
    return "".join(parts)


def _tokens(value: object, depth: int, limit: int) -> Iterator[str]:
    if depth > _DEPTH:
        yield "..."
    elif isinstance(value, str | bytes):
        yield repr(value[: limit + 1])
    elif isinstance(value, int) and not isinstance(value, bool) and (
            value.bit_length() > _BIG_INT_BITS):
        # str() of a huge int is quadratic (and refused beyond 4300 digits): count instead.
        digits = len(str(value)) if value.bit_length() < 14_000 else int(value.bit_length() * 0.30103) + 1
        yield f"<an integer of {digits} digits>"
    elif isinstance(value, Mapping):
        yield "{"
        for k, (key, item) in enumerate(value.items()):
            if k:
                yield ", "
            yield from _tokens(key, depth + 1, limit)
            yield ": "
            yield from _tokens(item, depth + 1, limit)
        yield "}"
    elif isinstance(value, list | tuple | set | frozenset):
        opening, closing = ("[", "]") if isinstance(value, list) else (
            ("(", ")") if isinstance(value, tuple) else ("{", "}"))
        yield opening
        for k, item in enumerate(value):
            if k:
                yield ", "
            yield from _tokens(item, depth + 1, limit)
        yield closing
    elif value is None or isinstance(value, bool | int | float):
        yield repr(value)
    else:  # dates from YAML and the like: their repr is short; anything else by its type
        text = repr(value) if type(value).__module__ == "datetime" else f"<{type(value).__name__}>"
        yield text
