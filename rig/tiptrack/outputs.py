"""Output files of the commands: their folders are created on demand, and a path that cannot be written to is
reported before any work is done (never after an hour of recording)."""

from __future__ import annotations

from pathlib import Path

from tiptrack.errors import InputError


def prepare_output(path: Path | None, option: str) -> Path | None:
    """Create the parent folder of ``path`` if needed; InputError naming ``option`` if that is impossible or
    the path is a folder."""
    if path is None:
        return None
    target = path.expanduser()
    if target.is_dir():
        raise InputError("is a folder; give a file name", where=option, value=str(path))
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"cannot create the output folder ({error.strerror})", where=option,
                         value=str(path)) from None
    return target
