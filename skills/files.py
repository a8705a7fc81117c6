"""Atomic file writes (a reader sees the old file or the new one, never half of one) and
bounded reads of description files."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from importlib import resources
from pathlib import Path

from trusstouch.skills.errors import InputError

MAX_TEXT_BYTES = 2**20
"""The largest description file read (catalogue, gripper, tower, mission, design request).
They are a few KB; the bound keeps a huge file from being read at all (SnakeYAML's
``codePointLimit`` is 3 MiB; pure-Python PyYAML parses 0.1 to 3 MB/s)."""


class TextFileError(InputError):
    """A text file that cannot be read: the message is the reason, without the path (each
    caller names the file its own way); ``line`` is where it went wrong, when known."""

    def __init__(self, reason: str, line: int | None = None) -> None:
        super().__init__(reason)
        self.line = line


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp_path, target)
    finally:
        tmp_path.unlink(missing_ok=True)


def write_text_atomic(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def read_text(path: str | Path, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a file of at most ``limit`` bytes; a larger file is refused after
    reading ``limit + 1`` bytes of it, not read whole.

    Raises:
        TextFileError: unreadable, too large, or not UTF-8 (with the line of the first bad
            byte).
    """
    try:
        with open(path, "rb") as f:
            data = f.read(limit + 1)
            size = max(os.fstat(f.fileno()).st_size, len(data))
    except OSError as e:
        raise TextFileError(str(e.strerror)) from e
    if len(data) > limit:
        raise TextFileError(f"{size} bytes, more than the limit of {limit}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        column = e.start - data.rfind(b"\n", 0, e.start)
        why = f"byte 0x{data[e.start]:02x} at column {column}: {e.reason}"
        raise TextFileError(f"not UTF-8 text ({why})", line) from e


def read_description(
    path: str | Path | None,
    package: str,
    resource: str,
    what: str,
    error: Callable[[str], Exception],
) -> tuple[str, str]:
    """The text of a description file (:func:`read_text`) and the name to cite it by;
    without a path, the packaged default ``package/resource``. A file that cannot be read
    raises ``error`` naming it."""
    if path is None:
        return resources.files(package).joinpath(resource).read_text(), f"default {what}"
    try:
        return read_text(path), str(path)
    except TextFileError as e:
        where = str(path) if e.line is None else f"{path}:{e.line}"
        raise error(f"cannot read {what} {where}: {e}") from e
