"""Operator conformance (tiptrack.devices.interfaces.Operator): every operator, shown a prompt, answers it as
the protocol says: a confirmation (``confirm``, ``move_tool``) answered is ``Answer(value="done")``, a scanned
serial is the text scanned, an abort raises OperatorAborted and no answer within the prompt's timeout raises
OperatorTimeout, once the timeout has passed in the station's run time.

Implementations, each with the bench side that answers it:

* the emulated operator in process, as the emulated station opens it (``st.operator``, EmulatedOperator): the
  world's hands answer; a test makes them abort or ignore a prompt through the backdoor (``operator_behaviour``);
  the tool's label is the truth's ``operator.tool_serial``;
* the emulated operator over the station's backdoor socket (``EmulatedOperator(BackdoorClient(path), st.clock)``),
  told to abort or ignore through the socket's ``operator_behaviour`` op;
* the run's recording wrapper around the in-process one (RecordingOperator, as ``open_station(prompt_log=...)``
  builds it);
* a person at a terminal (TerminalOperator) on a pseudo-terminal, and on a pair of pipes: the test types the
  answers into the terminal's input (a real file descriptor, so that the operator's select-based wait and its
  timeout run); the terminal's timeout is wall time (its clock is the wall clock here);
* a person at the station interface (tiptrack.web.operator.WebOperator): the test answers or aborts the prompt
  shown as the interface's requests do (``answer(id, value, by)``, ``abort(reason)``), from another thread.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import pytest

from tiptrack.clock import Clock, WallClock
from tiptrack.devices.errors import OperatorAborted, OperatorTimeout
from tiptrack.devices.interfaces import Answer, Operator, Prompt
from tiptrack.operators import EmulatedOperator, TerminalOperator, prompts
from tiptrack.operators.recording import RecordingOperator
from tiptrack.station.backdoor_client import BackdoorClient
from tiptrack.station.factory import Station as FactoryStation

pytestmark = pytest.mark.timeout(120)

ACTIONS = ("mount_imu", "move_tool", "seat_tool", "scan_serial", "confirm")
TYPED_SERIAL = "TT-424242"
TYPING_DELAY_S = 0.05  # wall time between the prompt and the person's answer


@dataclass
class OperatorUnderTest:
    operator: Operator
    clock: Clock  # the clock the prompt's timeout runs on
    timeout_s: float  # a short prompt timeout for the timeout test, on that clock
    serial: Callable[[], str]  # the text that a scan_serial prompt is answered with
    answer: Callable[[Prompt], None]  # the bench side answers the next prompt (as it would by itself)
    abort: Callable[[Prompt], None]  # the bench side aborts the next prompt
    ignore: Callable[[Prompt], None]  # the bench side leaves the next prompt unanswered
    reset: Callable[[], None]  # the bench side answers every prompt by itself again
    finish: list[Callable[[], None]] = field(default_factory=list)  # after each test (typing threads)


def _nothing(_prompt: Prompt) -> None:
    return None


# --------------------------------------------------------------------------------------------- emulated
def _emulated_controls(station: FactoryStation, behave: Callable[[str, str], None]) -> dict[str, Any]:
    def reset() -> None:
        for action in ACTIONS:
            behave(action, "answer")  # clears what a test queued for the action

    return {
        "clock": station.clock,
        "timeout_s": 2.0,
        "serial": lambda: str(station.truth()["operator"]["tool_serial"]),
        "answer": _nothing,
        "abort": lambda prompt: behave(prompt.action, "abort"),
        "ignore": lambda prompt: behave(prompt.action, "ignore"),
        "reset": reset,
    }


def _in_process_behaviour(station: FactoryStation) -> Callable[[str, str], None]:
    def behave(action: str, behaviour: str) -> None:
        station.emulator.backdoor.operator_behaviour(action, behaviour, 1)  # type: ignore[union-attr]

    return behave


@contextmanager
def _emulated_in_process(request: pytest.FixtureRequest) -> Iterator[OperatorUnderTest]:
    station: FactoryStation = request.getfixturevalue("emulated_station")
    assert isinstance(station.operator, EmulatedOperator)
    yield OperatorUnderTest(station.operator, **_emulated_controls(station, _in_process_behaviour(station)))


@contextmanager
def _emulated_over_socket(request: pytest.FixtureRequest) -> Iterator[OperatorUnderTest]:
    station: FactoryStation = request.getfixturevalue("emulated_station")
    path = str(request.getfixturevalue("backdoor_socket"))
    control = BackdoorClient(path)

    def behave(action: str, behaviour: str) -> None:
        control.request({"op": "operator_behaviour", "action": action, "behaviour": behaviour, "count": 1})

    operator = EmulatedOperator(BackdoorClient(path), station.clock, where=path)
    try:
        yield OperatorUnderTest(operator, **_emulated_controls(station, behave))
    finally:
        operator.close()
        control.close()


@contextmanager
def _recording(request: pytest.FixtureRequest) -> Iterator[OperatorUnderTest]:
    station: FactoryStation = request.getfixturevalue("emulated_station")
    log: list[dict[str, Any]] = []
    operator = RecordingOperator(station.operator, station.clock, log.append)
    yield OperatorUnderTest(operator, **_emulated_controls(station, _in_process_behaviour(station)))


# --------------------------------------------------------------------------------------------- terminal
class _Drain:
    """Reads what the operator writes to the terminal (so that its writes never block on a full buffer)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.text = bytearray()
        self.thread = threading.Thread(target=self._run, name="terminal-output", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while True:
            try:
                chunk = os.read(self.fd, 4096)
            except OSError:  # the terminal's other side closed
                return
            if not chunk:
                return
            self.text += chunk


def _terminal(type_into: int, stdin: IO[str], stdout: IO[str]) -> OperatorUnderTest:
    def typed(text: str) -> Callable[[Prompt], None]:
        def type_it(_prompt: Prompt) -> None:
            timer = threading.Timer(TYPING_DELAY_S, os.write, (type_into, text.encode()))
            timer.start()
            under_test.finish.append(timer.join)

        return type_it

    clock = WallClock()
    under_test = OperatorUnderTest(
        TerminalOperator(clock, stdin=stdin, stdout=stdout),
        clock=clock,
        timeout_s=0.5,
        serial=lambda: TYPED_SERIAL,
        answer=lambda prompt: typed(TYPED_SERIAL + "\n" if prompt.expects_text else "\n")(prompt),
        abort=typed("abort\n"),
        ignore=_nothing,
        reset=lambda: None,
    )
    return under_test


@contextmanager
def _terminal_on_a_pty(request: pytest.FixtureRequest) -> Iterator[OperatorUnderTest]:
    """The person's terminal: the operator reads and writes the pty's terminal side, the test types on the
    other side (canonical mode: a line is delivered when Enter is typed)."""
    controller, terminal = os.openpty()
    drain = _Drain(controller)
    stdin = open(terminal, encoding="utf-8", closefd=False)  # noqa: SIM115 - closed below
    stdout = open(terminal, "w", encoding="utf-8", closefd=False)  # noqa: SIM115
    try:
        yield _terminal(controller, stdin, stdout)
    finally:
        stdin.close()
        stdout.close()
        os.close(terminal)
        os.close(controller)
        drain.thread.join(timeout=2.0)


@contextmanager
def _terminal_on_pipes(request: pytest.FixtureRequest) -> Iterator[OperatorUnderTest]:
    input_read, input_write = os.pipe()
    output_read, output_write = os.pipe()
    drain = _Drain(output_read)
    stdin = open(input_read, encoding="utf-8")  # noqa: SIM115 - closed below
    stdout = open(output_write, "w", encoding="utf-8")  # noqa: SIM115
    try:
        yield _terminal(input_write, stdin, stdout)
    finally:
        stdin.close()
        stdout.close()
        os.close(input_write)
        drain.thread.join(timeout=2.0)
        os.close(output_read)


# --------------------------------------------------------------------------------------------- web
@contextmanager
def _web(request: pytest.FixtureRequest) -> Iterator[OperatorUnderTest]:
    from tiptrack.web.operator import WebOperator

    def when_shown(act: Callable[[WebOperator], None]) -> Callable[[Prompt], None]:
        def start(_prompt: Prompt) -> None:
            web = under_test.operator
            assert isinstance(web, WebOperator)

            def wait_then_act() -> None:
                deadline = time.monotonic() + 10.0
                while web.current is None and time.monotonic() < deadline:
                    time.sleep(0.005)
                time.sleep(TYPING_DELAY_S)
                act(web)

            thread = threading.Thread(target=wait_then_act, name="browser")
            thread.start()
            under_test.finish.append(thread.join)

        return start

    def click(web: WebOperator) -> None:
        shown = web.current
        assert shown is not None
        web.answer(shown.id, TYPED_SERIAL if shown.expects_text else "", "olga")

    def reset() -> None:
        under_test.operator = WebOperator(clock)  # an abort ends the run's operator for good: a new run's

    clock = WallClock()
    under_test = OperatorUnderTest(
        WebOperator(clock), clock=clock, timeout_s=0.5, serial=lambda: TYPED_SERIAL, answer=when_shown(click),
        abort=when_shown(lambda web: web.abort("aborted by olga at the station interface")), ignore=_nothing,
        reset=reset)
    yield under_test


IMPLEMENTATIONS = [
    pytest.param(_emulated_in_process, id="EmulatedOperator-in-process"),
    pytest.param(_emulated_over_socket, id="EmulatedOperator-backdoor-socket"),
    pytest.param(_recording, id="RecordingOperator"),
    pytest.param(_terminal_on_a_pty, id="TerminalOperator-pty"),
    pytest.param(_terminal_on_pipes, id="TerminalOperator-pipes"),
    pytest.param(_web, id="WebOperator"),
]


@pytest.fixture(scope="module")
def backdoor_socket(emulated_station: FactoryStation, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The emulated station's backdoor served on a Unix socket (closed with the station)."""
    path = tmp_path_factory.mktemp("backdoor") / "backdoor.sock"
    emulated_station.emulator.serve_backdoor(str(path))  # type: ignore[union-attr]
    return path


@pytest.fixture(scope="module", params=IMPLEMENTATIONS)
def opened(request: pytest.FixtureRequest) -> Iterator[OperatorUnderTest]:
    with request.param(request) as under_test:
        yield under_test


@pytest.fixture
def operator(opened: OperatorUnderTest) -> Iterator[OperatorUnderTest]:
    """The implementation; afterwards the bench side has finished typing and answers by itself again."""
    yield opened
    for finish in opened.finish:
        finish()
    opened.finish.clear()
    opened.reset()


def _asked(under_test: OperatorUnderTest, prompt: Prompt) -> Answer:
    under_test.answer(prompt)
    return under_test.operator.prompt(prompt)


# ------------------------------------------------------------------------------------------------ the tests
def test_is_an_operator_with_a_name(operator: OperatorUnderTest) -> None:
    assert isinstance(operator.operator, Operator)
    assert isinstance(operator.operator.name, str) and operator.operator.name


@pytest.mark.parametrize("prompt", [prompts.confirm("The chamber door is closed."), prompts.move_tool("pivot")],
                         ids=["confirm", "move_tool"])
def test_a_confirmation_answered_is_done(operator: OperatorUnderTest, prompt: Prompt) -> None:
    answer = _asked(operator, prompt)
    assert isinstance(answer, Answer)
    assert answer.value == "done"
    assert isinstance(answer.by, str) and answer.by


def test_a_scanned_serial_is_the_text_scanned(operator: OperatorUnderTest) -> None:
    answer = _asked(operator, prompts.scan_serial())
    assert isinstance(answer, Answer)
    assert answer.value == operator.serial()
    assert isinstance(answer.by, str) and answer.by


def test_an_abort_raises_operator_aborted_naming_the_action(operator: OperatorUnderTest) -> None:
    prompt = prompts.confirm("The IMU cable is plugged in.")
    operator.abort(prompt)
    with pytest.raises(OperatorAborted) as aborted:
        operator.operator.prompt(prompt)
    assert aborted.value.action == prompt.action


def test_no_answer_within_the_timeout_raises_operator_timeout_once_it_has_passed(operator: OperatorUnderTest) -> None:
    """The timeout is the prompt's, on the station's clock (run time; the terminal's is the wall clock): it
    has passed when the error comes, and not many times over."""
    prompt = Prompt(action="confirm", text="Nobody answers this.", timeout_s=operator.timeout_s)
    operator.ignore(prompt)
    start_ns = operator.clock.now_ns()
    wall_start = time.monotonic()
    with pytest.raises(OperatorTimeout) as timed_out:
        operator.operator.prompt(prompt)
    elapsed_s = (operator.clock.now_ns() - start_ns) * 1e-9
    assert timed_out.value.action == prompt.action
    assert prompt.timeout_s <= elapsed_s <= 2.0 * prompt.timeout_s + 1.0
    assert time.monotonic() - wall_start < 30.0
