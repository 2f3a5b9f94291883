"""Reading a limits file (YAML): a ``version`` string, an optional ``description``, and under ``phases`` per phase
per measurement name its ``unit``, ``low``, ``high``, ``marginal`` (each a number or null; left out: null) and a
one-line ``description``. The shipped file is rig/tiptrack/data/limits/tiptrack-limits.yaml.

The file is checked against the catalog of what the phases judge (tiptrack.limits.catalog): an unknown phase or
measurement, a declared measurement missing, a unit other than the catalog's, low above high, a negative band, a
band without a limit or a limit the phase's code needs left out is refused with an InputError naming the file, the
field (``phases.<phase>["<measurement>"].<field>``) and the value.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from tiptrack.errors import InputError
from tiptrack.limits.catalog import CATALOG, Declared
from tiptrack.limits.model import Limit, LimitsFile, PhaseLimits

DEFAULT_LIMITS_PATH = Path(__file__).resolve().parent.parent / "data" / "limits" / "tiptrack-limits.yaml"


class _Entry(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)

    unit: str
    low: float | None = None
    high: float | None = None
    marginal: float | None = Field(None, ge=0)
    description: str = Field(min_length=1)


class _Document(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    version: str = Field(min_length=1)
    description: str = ""
    phases: dict[str, dict[str, _Entry]]


class _UniqueKeyLoader(yaml.SafeLoader):
    """A YAML loader that refuses a key given twice in one mapping (the later would silently win)."""


def _mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise InputError("is given twice", where=f"line {key_node.start_mark.line + 1}", value=key)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)


def _field(loc: tuple[int | str, ...]) -> str:
    out = ""
    for depth, part in enumerate(loc):
        if depth == 2 and loc[0] == "phases":
            out += f'["{part}"]'
        else:
            out += f".{part}" if out else str(part)
    return out or "(top level)"


def _refusal(path: Path, error: ValidationError) -> InputError:
    first = error.errors()[0]
    kind = first["type"]
    message = {"missing": "is required", "extra_forbidden": "is not a known field"}.get(
        kind, first["msg"].removeprefix("Value error, "))
    more = len(error.errors()) - 1
    if more:
        message += f" (and {more} more problem{'s' if more > 1 else ''})"
    value = None if kind == "missing" else first.get("input")
    if isinstance(value, dict) and kind != "extra_forbidden":
        value = None
    return InputError(message, where=f"{path}: {_field(tuple(first['loc']))}", value=value)


def _check_entry(path: Path, phase: str, declared: Declared, entry: _Entry) -> Limit:
    def refuse(message: str, field: str, value: object) -> InputError:
        return InputError(message, where=f'{path}: phases.{phase}["{declared.name}"].{field}', value=value)

    if entry.unit != declared.unit:
        raise refuse(f"the phase measures it in {declared.unit!r}", "unit", entry.unit)
    if entry.low is not None and entry.high is not None and entry.low > entry.high:
        raise refuse(f"is above high ({entry.high:g})", "low", entry.low)
    needed = {"low": ("low",), "high": ("high",), "both": ("low", "high")}.get(declared.bounds, ())
    for side in needed:
        if getattr(entry, side) is None:
            raise refuse("is required: the phase's code uses it", side, None)
    if declared.bounds == "either" and entry.low is None and entry.high is None:
        raise refuse("needs a low or a high limit (or both)", "high", None)
    if entry.marginal is not None and entry.low is None and entry.high is None:
        raise refuse("a marginal band needs a limit", "marginal", entry.marginal)
    return Limit(name=declared.name, unit=entry.unit, low=entry.low, high=entry.high, marginal=entry.marginal,
                 description=entry.description)


def parse_limits(document: object, path: Path, sha256: str = "",
                 catalog: dict[str, tuple[Declared, ...]] = CATALOG) -> LimitsFile:
    """Validate a parsed limits document against ``catalog``; ``path`` names it in errors."""
    if not isinstance(document, dict):
        raise InputError("a limits file is a mapping (version, phases)", where=str(path),
                         value=type(document).__name__)
    try:
        parsed = _Document.model_validate(document)
    except ValidationError as error:
        raise _refusal(path, error) from None
    for phase in parsed.phases:
        if phase not in catalog:
            raise InputError(f"unknown phase; the phases are: {', '.join(catalog)}", where=f"{path}: phases",
                             value=phase)
    phases = []
    for phase, declarations in catalog.items():
        given = parsed.phases.get(phase, {})
        known = {d.name for d in declarations}
        for name in given:
            if name not in known:
                raise InputError(f"is not a measurement phase {phase} judges; it judges: "
                                 f"{', '.join(sorted(known)) or 'nothing'}", where=f"{path}: phases.{phase}",
                                 value=name)
        for declared in declarations:
            if declared.name not in given:
                raise InputError(f"a limit of phase {phase} is missing: {declared.unit or 'no unit'}, "
                                 f"the phase judges it", where=f"{path}: phases.{phase}", value=declared.name)
        limits = tuple(_check_entry(path, phase, d, given[d.name]) for d in declarations)
        phases.append(PhaseLimits(phase, limits, str(path)))
    return LimitsFile(path=path, version=parsed.version, sha256=sha256, phases=tuple(phases),
                      description=parsed.description)


def load_limits(path: Path | str | None = None, catalog: dict[str, tuple[Declared, ...]] = CATALOG) -> LimitsFile:
    """Read and validate a limits file (None: the shipped one)."""
    target = Path(path).expanduser() if path is not None else DEFAULT_LIMITS_PATH
    try:
        data = target.read_bytes()
    except OSError as error:
        raise InputError(f"cannot read the limits file ({error.strerror})", where=str(target)) from None
    try:
        document = yaml.load(data.decode("utf-8"), Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except UnicodeDecodeError:
        raise InputError("not a text file", where=str(target)) from None
    except yaml.YAMLError as error:
        raise InputError(f"not valid YAML ({str(error).splitlines()[0]})", where=str(target)) from None
    except InputError as error:
        raise InputError(str(error), where=str(target)) from None
    return parse_limits(document, target.resolve(), hashlib.sha256(data).hexdigest(), catalog)
