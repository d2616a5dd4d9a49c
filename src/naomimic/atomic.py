"""Output files that appear whole or not at all, and the checks that can refuse them before any work.

Each is written under a temporary name beside it and renamed into place once complete, so an interrupted
or failed run (Ctrl-C while a video encodes, a full disk) leaves neither a partial file nor the temporary.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO

from .errors import InputError


def check_suffix(path: Path, suffixes: Sequence[str]) -> None:
    """`InputError` unless ``path``'s suffix is one of ``suffixes`` (its writer's types)."""
    if path.suffix.lower() not in suffixes:
        raise InputError(path, f"unknown output type {path.suffix or '(none)'}: use {', '.join(suffixes)}")


def check_writable(path: Path, folder: Path) -> None:
    """`InputError` for ``path`` unless a file can be made (and is removed again) in ``folder``:
    permissions alone do not tell (root, read-only or virtual file systems)."""
    try:
        _new_file(folder / path.name).unlink()
    except OSError as error:
        raise _refused(path, error) from None


def _refused(path: Path, error: OSError) -> InputError:
    """The one line for a file system's refusal to make or write ``path``."""
    return InputError(path, f"cannot be written: {error.strerror or error}")


@contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``, with its suffix (writers that choose the format by it, such as
    ffmpeg and matplotlib, see the same), renamed to ``path`` when the block ends and removed if it raises;
    the file system's refusal (no room, no permission) is an `InputError` naming ``path``."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = _new_file(path)
    except OSError as error:
        raise _refused(path, error) from None
    try:
        yield temporary
        os.replace(temporary, path)
    except BaseException as error:
        temporary.unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise _refused(path, error) from None
        raise


def _new_file(path: Path) -> Path:
    """A new, empty file of a random name beside ``path``, made as `open` makes one (its permissions by the
    umask, where `tempfile.mkstemp` would give 0600, leaving a report unreadable to others)."""
    while True:
        temporary = path.with_name(f".{path.stem}.{secrets.token_hex(4)}{path.suffix}")
        try:
            os.close(os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return temporary
        except FileExistsError:
            continue


def write_atomically(path: str | Path, write: Callable[[TextIO], object]) -> None:
    """Call ``write(file)`` on a text file that becomes ``path`` once it returns (`replacing`)."""
    with replacing(path) as temporary, open(temporary, "w", newline="") as f:
        write(f)


def write_text(path: str | Path, text: str) -> Path:
    """``text`` written to ``path`` (`replacing`); returns ``path``."""
    write_atomically(path, lambda f: f.write(text))
    return Path(path)
