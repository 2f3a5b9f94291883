"""What a record says about what was tested, where, with what and by whom, and the check that the station's
instruments are in calibration before a run starts.

Every record carries (``record.traceability``): the tool's part number and revision (``--part-number``,
``--revision``; by default the station file's ``product``), its batch and slot (``--batch``, ``--slot``, may be
empty), the station's and its fixture's ids, the operator, the software version and git commit, the limits file's
version, and each instrument's calibration certificate and due date. An instrument without a certificate in the
station file, or whose certificate's due date has passed, refuses the run before anything moves.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import asdict, dataclass, field
from typing import Any

from tiptrack.errors import InputError
from tiptrack.limits import LimitsFile
from tiptrack.station.config import StationConfig

INSTRUMENT_NAMES = {"stage": "reference stage", "turntable": "rate table", "chamber": "thermal chamber",
                    "cameras": "cameras"}


def utc_today() -> _dt.date:
    return _dt.datetime.now(_dt.timezone.utc).date()


def check_calibration(config: StationConfig, today: _dt.date) -> dict[str, dict[str, str]]:
    """Each instrument's ``{certificate, due}`` (ISO date); InputError naming the station file, the instrument, its
    certificate and the date if one has none or its calibration has lapsed (a certificate is valid through its due
    date)."""
    where = str(config.source) if config.source is not None else config.name
    out: dict[str, dict[str, str]] = {}
    for instrument in config.instruments():
        certificate = getattr(config.calibration, instrument)
        name = INSTRUMENT_NAMES[instrument]
        if certificate is None:
            raise InputError(f"the {name} has no calibration certificate; add calibration.{instrument}: "
                             "{certificate: ID, due: YYYY-MM-DD}", where=f"{where}: calibration.{instrument}")
        if certificate.due < today:
            raise InputError(f"the {name}'s calibration (certificate {certificate.certificate}) was due on "
                             f"{certificate.due.isoformat()} and has lapsed (today is {today.isoformat()}): "
                             "recalibrate it and update the station file before a run",
                             where=f"{where}: calibration.{instrument}.due", value=certificate.due.isoformat())
        out[instrument] = {"certificate": certificate.certificate, "due": certificate.due.isoformat()}
    return out


def _text(value: str | None, option: str) -> str | None:
    if value is None:
        return None
    text = value.strip()
    if not text or any(not c.isprintable() for c in text):
        raise InputError("must be printable text, not empty", where=option, value=value)
    return text


def _optional(value: str | None, option: str) -> str | None:
    """Batch and slot: printable text, or empty."""
    if value is None or not value.strip():
        return None if value is None else ""
    return _text(value, option)


@dataclass(frozen=True)
class Traceability:
    part_number: str
    revision: str
    batch: str
    slot: str
    station_id: str
    fixture_id: str
    operator: str
    software_version: str
    git_commit: str | None
    limits_version: str
    calibration_due: dict[str, dict[str, str]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    def unit(self, serial: str) -> dict[str, str]:
        """The tool under test, as the record's ``unit`` gives it to the results database."""
        return {"serial": serial, "part_number": self.part_number, "revision": self.revision, "batch": self.batch,
                "slot": self.slot}


@dataclass(frozen=True)
class Product:
    """What the run's options say about the tool (None: not given)."""

    part_number: str | None = None
    revision: str | None = None
    batch: str | None = None
    slot: str | None = None

    def checked(self) -> Product:
        return Product(_text(self.part_number, "--part-number"), _text(self.revision, "--revision"),
                       _optional(self.batch, "--batch"), _optional(self.slot, "--slot"))


def traceability(config: StationConfig, product: Product, *, operator: str, software: dict[str, Any],
                 limits: LimitsFile, today: _dt.date) -> Traceability:
    """A new run's traceability: the options over the station file's product; InputError for a part number or
    revision neither gives, or an instrument out of calibration."""
    product = product.checked()
    where = str(config.source) if config.source is not None else config.name
    part_number = product.part_number or (config.product.part_number if config.product else None)
    revision = product.revision or (config.product.revision if config.product else None)
    for value, option, field_name in ((part_number, "--part-number", "part_number"),
                                      (revision, "--revision", "revision")):
        if not value:
            raise InputError(f"the run needs the tool's {field_name.replace('_', ' ')}: give {option}, or "
                             f"product.{field_name} in the station file ({where})", where=option)
    return Traceability(part_number=str(part_number), revision=str(revision), batch=product.batch or "",
                        slot=product.slot or "", station_id=config.identity, fixture_id=config.fixture_id,
                        operator=operator, software_version=str(software.get("version")),
                        git_commit=software.get("git_commit"), limits_version=limits.version,
                        calibration_due=check_calibration(config, today))


def check_resumed(recorded: dict[str, Any], product: Product) -> None:
    """A resumed run keeps the part, revision, batch and slot it was started with: an option that says otherwise
    is refused."""
    product = product.checked()
    for key, option, given in (("part_number", "--part-number", product.part_number),
                               ("revision", "--revision", product.revision), ("batch", "--batch", product.batch),
                               ("slot", "--slot", product.slot)):
        if given is not None and key in recorded and recorded[key] != given:
            raise InputError(f"the run was started with {option} {recorded[key]!r}; a resumed run keeps it",
                             where=option, value=given)
