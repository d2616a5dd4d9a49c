"""Output files that appear whole or not at all.

Each is written under a temporary name beside it and renamed into place once complete, so an interrupted
or failed run (Ctrl-C while a video encodes, a full disk) leaves neither a partial file nor the temporary.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO

from .errors import InputError


@contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``, with its suffix (writers that choose the format by it, such as
    ffmpeg and matplotlib, see the same), renamed to ``path`` when the block ends and removed if it raises;
    the file system's refusal (no room, no permission) is an `InputError` naming ``path``."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
        os.close(fd)
    except OSError as error:
        raise InputError(path, f"cannot be written: {error.strerror or error}") from None
    temporary = Path(name)
    try:
        yield temporary
        os.replace(temporary, path)
    except BaseException as error:
        temporary.unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise InputError(path, f"cannot be written: {error.strerror or error}") from None
        raise


def write_atomically(path: str | Path, write: Callable[[TextIO], object]) -> None:
    """Call ``write(file)`` on a text file that becomes ``path`` once it returns (`replacing`)."""
    with replacing(path) as temporary, open(temporary, "w", newline="") as f:
        write(f)


def write_text(path: str | Path, text: str) -> Path:
    """``text`` written to ``path`` (`replacing`); returns ``path``."""
    write_atomically(path, lambda f: f.write(text))
    return Path(path)
