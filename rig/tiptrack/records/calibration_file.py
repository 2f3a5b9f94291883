"""The tool's calibration file (``calibration.yaml``): versioned, JSON-schema'd, checksummed, and loadable
back into the core.

Sections (all SI): ``imu`` (the core's ImuParameters as ``ImuParameters.to_dict()`` gives it, optionally the
spec name and the temperatures), ``thermal`` (the temperature model), ``tip`` (``offset_b_m``, the tip in IMU
body axes) and ``camera_rig``
(the rig reference). The schema is ``data/schemas/calibration-v1.schema.json`` in the package. The checksum is
SHA-256 over the canonical JSON of the document without its ``checksum`` key (sorted keys, compact separators,
floats as Python ``repr``, which YAML round-trips exactly), so any edit that is not re-signed is refused.

:func:`load_calibration` refuses a broken schema or checksum with an InputError naming the file, the field and
the value, before anything moves.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tiptrack.errors import InputError, TipTrackError
from tiptrack.records.atomic import write_atomic
from tiptrack.records.jsonable import to_jsonable

CALIBRATION_FORMAT = "tiptrack-calibration"
CALIBRATION_VERSION = 1
SCHEMA_PATH = Path(__file__).resolve().parent.parent / "data" / "schemas" / "calibration-v1.schema.json"
SECTIONS = ("imu", "thermal", "tip", "camera_rig")


@lru_cache(maxsize=1)
def calibration_schema() -> dict[str, Any]:
    return json.loads(SCHEMA_PATH.read_text())


def canonical_bytes(document: dict[str, Any]) -> bytes:
    body = {k: v for k, v in document.items() if k != "checksum"}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False).encode()


def checksum(document: dict[str, Any]) -> str:
    return hashlib.sha256(canonical_bytes(document)).hexdigest()


def _field_path(error: Any) -> str:
    path = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in error.absolute_path)
    return path.lstrip(".") or "(document)"


def validate_document(document: Any, where: str) -> None:
    """Schema check; InputError naming ``where``, the first offending field and its value."""
    import jsonschema

    if not isinstance(document, dict):
        raise InputError("a calibration file is a YAML mapping", where=where, value=type(document).__name__)
    validator = jsonschema.Draft202012Validator(calibration_schema())
    errors = sorted(validator.iter_errors(document), key=lambda e: (len(list(e.absolute_path)), str(e.path)))
    if errors:
        first = errors[0]
        instance = first.instance
        shown = instance if not isinstance(instance, (dict, list)) or len(json.dumps(instance)) < 120 else "..."
        raise InputError(f"field {_field_path(first)}: {first.message}"
                         f" (schema {SCHEMA_PATH.name})", where=where, value=shown)


def build_document(*, tool_serial: str, created: str, software: dict[str, Any], station: str, operator: str,
                   sections: dict[str, Any], provenance: dict[str, str]) -> dict[str, Any]:
    """A signed calibration document from the sections produced by a run."""
    document: dict[str, Any] = {
        "format": CALIBRATION_FORMAT,
        "version": CALIBRATION_VERSION,
        "tool_serial": tool_serial,
        "created": created,
        "station": station,
        "operator": operator,
        "software": {"version": str(software.get("version")), "git_commit": software.get("git_commit")},
        "phases": dict(provenance),
    }
    for name in SECTIONS:
        if name in sections and sections[name] is not None:
            document[name] = to_jsonable(sections[name])
    document = json.loads(json.dumps(document))  # plain types only
    document["checksum"] = {"algorithm": "sha256", "value": checksum(document)}
    validate_document(document, "calibration (being written)")
    return document


def write_calibration(path: Path, document: dict[str, Any]) -> None:
    header = ("# TipTrack tool calibration, version 1 (schema: calibration-v1.schema.json, SI units).\n"
              "# Do not edit: the checksum covers every field; an edited file is refused on load.\n")
    write_atomic(path, header + yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=120))


@dataclass(frozen=True)
class Calibration:
    """A loaded, verified calibration file."""

    path: Path
    document: dict[str, Any]

    @property
    def tool_serial(self) -> str:
        return str(self.document["tool_serial"])

    def sections(self) -> dict[str, Any]:
        return {name: self.document[name] for name in SECTIONS if name in self.document}

    def section(self, name: str) -> dict[str, Any]:
        if name not in self.document:
            raise InputError(f"has no '{name}' section (present: {', '.join(self.sections()) or 'none'})",
                             where=str(self.path))
        return self.document[name]

    @property
    def tip_offset_m(self) -> np.ndarray:
        return np.asarray(self.section("tip")["offset_b_m"], dtype=float)

    def imu_parameters(self) -> Any:
        """The IMU section as the core's ``tiptrack._core.ImuParameters``."""
        return imu_parameters_from_section(self.section("imu"), where=f"{self.path}: imu")

    def imu_error_model(self, seed: int = 0) -> Any:
        """The core's ``ImuErrorModel`` of this unit (its ``correct`` applies the calibration)."""
        from tiptrack import _core
        from tiptrack.imu_specs import DEFAULT_SPEC, load_spec

        spec = load_spec(self.section("imu").get("spec", DEFAULT_SPEC))
        return _core.ImuErrorModel(spec, self.imu_parameters(), _core.ErrorSwitches.all_on(), seed)


def imu_parameters_from_section(section: dict[str, Any], where: str) -> Any:
    from tiptrack import _core

    factory = getattr(_core.ImuParameters, "from_dict", None)
    if factory is None:
        raise TipTrackError(f"{where}: this build of tiptrack._core cannot construct ImuParameters from values "
                            "(it needs the ImuParameters.from_dict binding)")
    fields = {k: v for k, v in section.items() if k in ("gyro", "accel", "g_sensitivity")}
    try:
        return factory(fields)
    except (ValueError, TypeError, KeyError) as error:
        raise InputError(str(error), where=where) from None


def load_calibration(path: Path) -> Calibration:
    """Read, schema-check and checksum-check a calibration file (InputError naming file, field and value)."""
    where = str(path)
    try:
        text = Path(path).read_text()
    except OSError as error:
        raise InputError(f"cannot read the calibration file ({error.strerror})", where=where) from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise InputError(f"not valid YAML ({error})", where=where) from None
    validate_document(document, where)
    expected = document["checksum"]["value"]
    try:
        actual = checksum(document)
    except ValueError as error:  # NaN/inf
        raise InputError(f"holds a non-finite number ({error})", where=where) from None
    if actual != expected:
        raise InputError(f"field checksum.value: the content does not match its SHA-256 checksum (content hashes "
                         f"to {actual}); the file was edited or damaged", where=where, value=expected)
    return Calibration(path=Path(path), document=document)
