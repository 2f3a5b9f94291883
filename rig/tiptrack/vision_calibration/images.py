"""Image discovery and the naming rule for synchronised multi-camera sets.

Rule: every image is ``<camera><NN>.<ext>`` in one folder, ``<camera>`` a name (letters, digits, ``_``, ``-``,
not ending in a digit unless followed by ``_`` or ``-``) and ``NN`` the trailing number of the board pose.
Images with the same NN were taken at the same instant. Examples: ``left01.jpg``/``right01.jpg``;
``cam1_07.png``…``cam4_07.png``. Cameras are ordered by name (natural order: cam2 before cam10); in a rig they
should be named so that neighbours are adjacent in that order (pairwise stereo runs on neighbours).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from tiptrack.errors import InputError

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm"}
_NAME = re.compile(r"^(?P<camera>.*?[A-Za-z].*?)[_-]?(?P<view>\d+)$")


def _natural_key(text: str) -> list[object]:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", text)]


@dataclass
class ImageSet:
    """Images per camera, keyed by view id (the NN of the file name)."""

    cameras: dict[str, dict[str, Path]] = field(default_factory=dict)
    ignored: list[tuple[Path, str]] = field(default_factory=list)

    @property
    def camera_names(self) -> list[str]:
        return sorted(self.cameras, key=_natural_key)

    @property
    def view_ids(self) -> list[str]:
        ids = {view for views in self.cameras.values() for view in views}
        return sorted(ids, key=lambda v: (int(v), v))


def discover_images(directory: Path) -> ImageSet:
    if not directory.exists():
        raise InputError("image folder does not exist", where="--images", value=str(directory))
    if not directory.is_dir():
        raise InputError("not a folder", where="--images", value=str(directory))
    images = ImageSet()
    for path in sorted(directory.iterdir()):
        if path.suffix.lower() not in IMAGE_SUFFIXES or not path.is_file():
            continue
        match = _NAME.match(path.stem)
        if not match:
            images.ignored.append((path, "name does not follow <camera><NN>"))
            continue
        images.cameras.setdefault(match.group("camera"), {})[match.group("view")] = path
    if not images.cameras:
        raise InputError(
            "no calibration images (expected <camera><NN>.png/.jpg, e.g. left01.jpg)", where=str(directory)
        )
    return images
