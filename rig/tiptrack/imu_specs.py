"""IMU parameter sets: resolve a spec name (``3dm-gx1``) or a YAML path, and load it through the C++ loader.

The shipped sets live in ``data/imu_specs/<name>.yaml`` inside the installed package. Loading goes through the
one C++ loader (``tiptrack._core.ImuSpec.load``), whose ``SpecError`` (naming file, field and value) becomes
an :class:`~tiptrack.errors.InputError`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from tiptrack.errors import InputError

SPEC_DIRECTORY = Path(__file__).resolve().parent / "data" / "imu_specs"
DEFAULT_SPEC = "3dm-gx1"


def available_specs() -> list[str]:
    """Names of the shipped parameter sets, sorted."""
    return sorted(path.stem for path in SPEC_DIRECTORY.glob("*.yaml"))


def resolve_spec_path(name_or_path: str | Path) -> Path:
    """A shipped spec name, or a path to a YAML file, -> the file's path. Unknown names list the known ones."""
    text = str(name_or_path)
    candidate = Path(text).expanduser()
    looks_like_path = candidate.suffix in {".yaml", ".yml"} or "/" in text or "\\" in text
    if looks_like_path:
        if not candidate.is_file():
            raise InputError("IMU spec file not found", where="--spec", value=text)
        return candidate
    shipped = SPEC_DIRECTORY / f"{text}.yaml"
    if shipped.is_file():
        return shipped
    raise InputError(f"unknown IMU spec; available: {', '.join(available_specs())}", where="--spec", value=text)


def load_spec(name_or_path: str | Path) -> Any:
    """Load a spec (name or path) as the bound ``tiptrack._core.ImuSpec``."""
    from tiptrack import _core

    path = resolve_spec_path(name_or_path)
    try:
        return _core.ImuSpec.load(str(path))
    except _core.SpecError as error:
        raise InputError(str(error)) from None
