"""What opening and closing a station reports: the self-check per device, and the teardown per device."""

from __future__ import annotations

from dataclasses import dataclass, field

from tiptrack.devices.interfaces import DeviceIdentity


@dataclass(frozen=True)
class DeviceCheck:
    """One device's self-check: who answered (identity, firmware), what its error queue held, and whether it
    passed. ``problems`` says why not (an error read from the device, or the exception that stopped the check)."""

    device: str  # 'imu', 'turntable', 'chamber', 'stage', 'cameras'
    identity: DeviceIdentity | None
    errors: tuple[str, ...] = ()  # the device's error queue / error registers, as read
    problems: tuple[str, ...] = ()
    details: dict[str, object] = field(default_factory=dict)

    @property
    def firmware(self) -> str:
        return self.identity.firmware if self.identity is not None else ""

    @property
    def ok(self) -> bool:
        return self.identity is not None and not self.errors and not self.problems

    def summary(self) -> str:
        who = f"{self.identity.model} fw {self.identity.firmware}" if self.identity else "no identity"
        status = "ok" if self.ok else "FAILED: " + "; ".join(self.errors + self.problems)
        return f"{self.device}: {who} - {status}"


@dataclass(frozen=True)
class SelfCheckReport:
    devices: tuple[DeviceCheck, ...]

    @property
    def ok(self) -> bool:
        return all(check.ok for check in self.devices)

    def __getitem__(self, device: str) -> DeviceCheck:
        for check in self.devices:
            if check.device == device:
                return check
        raise KeyError(f"no self-check for {device!r}; have {[c.device for c in self.devices]}")

    def summary(self) -> str:
        return "\n".join(check.summary() for check in self.devices)


@dataclass(frozen=True)
class SafeResult:
    """One device's teardown: ok, or the error that its ``safe()`` raised (reported, never raised)."""

    device: str
    ok: bool
    error: str = ""


@dataclass(frozen=True)
class SafeReport:
    results: tuple[SafeResult, ...]

    @property
    def ok(self) -> bool:
        return all(result.ok for result in self.results)

    def __getitem__(self, device: str) -> SafeResult:
        for result in self.results:
            if result.device == device:
                return result
        raise KeyError(f"no teardown result for {device!r}")
