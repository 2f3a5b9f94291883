"""The emulated operator: carries each prompt's action out in the emulated world through the world's public
backdoor (its ``operator`` op: the emulated hands move the tool, turn the IMU fixture, read the tool's label),
then answers as a person would.

The channel is the backdoor in process (the emulated station's) or a ``tiptrack emulate``'s backdoor socket in
another process (``--operator emulated:SOCKET``). A test can tell the world's hands to abort an action or to
ignore it (the backdoor's ``operator_behaviour`` op): the operator then aborts, or lets the prompt time out in
the station's run time.
"""

from __future__ import annotations

import logging
from typing import Any, Protocol

from tiptrack.clock import Clock
from tiptrack.devices.errors import OperatorAborted, OperatorTimeout
from tiptrack.devices.interfaces import Answer, Prompt
from tiptrack.errors import TipTrackError

logger = logging.getLogger(__name__)


class BackdoorChannel(Protocol):
    def request(self, request: dict[str, Any]) -> dict[str, Any]: ...

    def close(self) -> None: ...


class EmulatedOperator:
    def __init__(self, channel: BackdoorChannel, clock: Clock, where: str = "in process") -> None:
        self.channel = channel
        self.clock = clock
        self.where = where

    @property
    def name(self) -> str:
        return "emulated"

    def prompt(self, prompt: Prompt) -> Answer:
        reply = self.channel.request({"op": "operator", "action": prompt.action, "parameters": prompt.parameters})
        if not reply.get("ok", False):
            raise TipTrackError(f"the emulated operator could not {prompt.action}: {reply.get('error')}")
        answer = reply.get("answer")
        logger.info("emulated operator: %s %s -> %s", prompt.action, prompt.parameters, answer)
        if answer == "abort":
            raise OperatorAborted(prompt.action, f"the operator aborted at the prompt {prompt.action!r}")
        if answer is None:  # the hands were told to ignore it: no answer comes
            self.clock.sleep(prompt.timeout_s)
            raise OperatorTimeout(prompt.action, f"no answer to the operator prompt {prompt.action!r} within "
                                                 f"{prompt.timeout_s:g} s")
        return Answer(value=str(answer), by=f"emulated ({self.where})")

    def close(self) -> None:
        self.channel.close()


class PersonAtEmulatedStation:
    """A person answers (``person``, e.g. the terminal operator) and the emulated world's hands carry the action
    out once they have: ``--operator terminal`` on the emulated station, where nobody's hands reach the emulated
    IMU. The answer is the person's (a scanned serial as they typed it)."""

    def __init__(self, person: Any, hands: EmulatedOperator) -> None:
        self.person = person
        self.hands = hands

    @property
    def name(self) -> str:
        return str(self.person.name)

    def prompt(self, prompt: Prompt) -> Answer:
        answer = self.person.prompt(prompt)
        self.hands.prompt(prompt)
        return answer

    def close(self) -> None:
        self.person.close()
        self.hands.close()
