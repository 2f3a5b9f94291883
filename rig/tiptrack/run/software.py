"""Which software made a record: the package version and the git commit of the checkout it runs from."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from tiptrack import __version__


def _git(folder: Path, *arguments: str) -> str | None:
    try:
        result = subprocess.run(["git", "-C", str(folder), *arguments], capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return result.stdout.strip() if result.returncode == 0 else None


def software_info() -> dict[str, Any]:
    """{version, git_commit, git_dirty, python}. The commit is that of the checkout holding this package
    (a developer install) or of the current folder's TipTrack checkout (an installed package run from the
    clone it was built from); ``TIPTRACK_GIT_COMMIT`` overrides both (a packaged install)."""
    commit = os.environ.get("TIPTRACK_GIT_COMMIT")
    dirty: bool | None = None
    if not commit:
        for folder in (Path(__file__).resolve().parent, Path.cwd()):
            top = _git(folder, "rev-parse", "--show-toplevel")
            if top and (Path(top) / "rig" / "tiptrack" / "cli.py").is_file():
                commit = _git(folder, "rev-parse", "HEAD")
                status = _git(folder, "status", "--porcelain", "--untracked-files=no")
                dirty = bool(status) if status is not None else None
                break
    return {"version": __version__, "git_commit": commit, "git_dirty": dirty,
            "python": sys.version.split()[0]}
