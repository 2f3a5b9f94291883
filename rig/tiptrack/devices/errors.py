"""Typed device errors. Each names the device and, where the device gave one, its own error code."""

from __future__ import annotations

from tiptrack.errors import TipTrackError


class DeviceError(TipTrackError):
    """A device did not do what was asked. ``device`` names it (e.g. 'turntable /dev/pts/3'), ``code`` is the
    device's own error code if it returned one."""

    def __init__(self, device: str, message: str, code: int | str | None = None) -> None:
        self.device = device
        self.code = code
        suffix = f" (device code {code})" if code is not None else ""
        super().__init__(f"{device}: {message}{suffix}")


class DeviceTimeout(DeviceError):
    """No (complete) answer within the call's deadline."""


class DeviceProtocolError(DeviceError):
    """A malformed, corrupt or unexpected frame (bad checksum, wrong length, wrong echo)."""


class DeviceRejected(DeviceError):
    """The device answered with a NACK, an exception response, an abort code or an error-queue entry."""


class DeviceDisconnected(DeviceError):
    """The transport went away (port closed, adapter unplugged)."""


class DeviceLimitError(DeviceError):
    """A request outside the configured limits; refused on the host before anything was sent."""


class DeviceFault(DeviceError):
    """The device reports a fault state (drive fault, stuck chamber, overshoot alarm)."""


class OperatorStop(TipTrackError):
    """The operator did not carry out a prompt: the run ends ABORTED, with the phase named, through the bounded
    teardown. ``action`` is the prompt's action."""

    def __init__(self, action: str, message: str) -> None:
        self.action = action
        super().__init__(message)


class OperatorTimeout(OperatorStop):
    """No answer to a prompt within its timeout."""


class OperatorAborted(OperatorStop):
    """The operator answered a prompt with abort."""
