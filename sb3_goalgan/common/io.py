"""Files that a kill at any moment leaves whole: the old version or the new one, never a torn mix."""

from __future__ import annotations

import json
import os
from typing import Any


class DamagedFileError(ValueError):
    """A file that exists but cannot be read as what it should be (truncated, garbled): the message names it."""


def fsync_dir(path: str) -> None:
    """Flush a folder's entries (a rename into it, a new file) to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_text(path: str, text: str) -> None:
    """Write ``text`` to ``path`` so that a kill at any moment leaves the old file or the new one, whole: written
    to a temporary file beside it, flushed (``fsync``), then renamed over it (``os.replace`` is atomic)."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f".{os.path.basename(path)}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(folder)


def atomic_write_json(path: str, obj: Any, **dump_kwargs: Any) -> None:
    """:func:`atomic_write_text` of ``json.dumps(obj, **dump_kwargs)``."""
    atomic_write_text(path, json.dumps(obj, **dump_kwargs))


def read_json(path: str) -> Any:
    """The JSON in ``path``; a truncated or garbled file raises :class:`DamagedFileError` naming it."""
    try:
        with open(path) as f:
            return json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DamagedFileError(f"{path}: not valid JSON ({exc})") from exc


def replace_marked_block(path: str, start: str, end: str, body: str) -> bool:
    """Replace the text between the marker lines ``start`` and ``end`` of the file ``path`` with ``body``
    (atomically); ``False`` (file unchanged) if a marker is missing."""
    with open(path) as f:
        text = f.read()
    if start not in text or end not in text or text.index(start) > text.index(end):
        return False
    head, tail = text[: text.index(start) + len(start)], text[text.index(end):]
    atomic_write_text(path, head + "\n" + body.strip("\n") + "\n" + tail)
    return True
