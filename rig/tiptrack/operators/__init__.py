"""The operator: what a person (or a robot cell) does at the bench, as prompts with a machine-readable action.

* ``prompts.py``: the standard prompts (mount the IMU in a fixture orientation, with its picture; move or seat
  the tool; scan the serial; confirm);
* ``terminal.py``: a person at the terminal (a barcode scanner types and presses Enter);
* ``emulated.py``: the emulated operator, who carries the action out in the emulated world through its
  backdoor (in process, or over ``tiptrack emulate``'s socket) and answers;
* ``fixture.py``: the ``Fixture`` that moves the tool and turns the IMU by asking the operator;
* ``recording.py``: the run's wrapper that puts every prompt and answer in the record.

The protocols are ``Operator`` and ``Fixture`` in tiptrack.devices.interfaces; ``make_operator`` builds one
from its command-line form (``terminal``, ``emulated``, ``emulated:SOCKET``).
"""

from tiptrack.operators.emulated import EmulatedOperator
from tiptrack.operators.fixture import OperatorFixture
from tiptrack.operators.select import OPERATOR_KINDS, OperatorChoice, parse_operator
from tiptrack.operators.terminal import TerminalOperator

__all__ = ["OPERATOR_KINDS", "EmulatedOperator", "OperatorChoice", "OperatorFixture", "TerminalOperator",
           "parse_operator"]
