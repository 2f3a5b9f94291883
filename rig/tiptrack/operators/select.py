"""The operator's command-line form: ``terminal`` (a person at this terminal), ``emulated`` (the emulated
operator of the built-in emulated station) or ``emulated:SOCKET`` (the emulated operator of a ``tiptrack
emulate`` in another process, through its backdoor socket)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tiptrack.errors import InputError

OPERATOR_KINDS = ("terminal", "emulated", "web")  # web: a person at the station interface (tiptrack station serve)


@dataclass(frozen=True)
class OperatorChoice:
    kind: str  # 'terminal' | 'emulated' | 'web'
    socket: Path | None = None  # emulated:SOCKET

    def __str__(self) -> str:
        return self.kind + (f":{self.socket}" if self.socket is not None else "")


def parse_operator(text: str, where: str = "--operator") -> OperatorChoice:
    kind, _, rest = text.partition(":")
    if kind not in OPERATOR_KINDS or (kind == "terminal" and rest) or (kind == "web" and _):
        raise InputError("choose terminal, web, emulated or emulated:SOCKET (the backdoor socket of a `tiptrack "
                         "emulate`)", where=where, value=text)
    if kind == "emulated" and rest:
        return OperatorChoice("emulated", Path(rest))
    if kind == "emulated" and _ == ":":
        raise InputError("emulated: needs the socket path after the colon", where=where, value=text)
    return OperatorChoice(kind)
