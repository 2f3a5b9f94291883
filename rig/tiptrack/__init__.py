"""TipTrack: the hardware-in-the-loop test rig around the SDINS + multi-camera tool tracker.

The C++ core is ``tiptrack._core``; this package is the Python harness (CLI, drivers, emulators,
procedures and records).
"""

import logging

__version__ = "0.1.0"

# a library's loggers write nowhere until the application says where (tiptrack.logs: run_log, console_logging);
# without this, Python's last-resort handler would print every warning on stderr
logging.getLogger(__name__).addHandler(logging.NullHandler())
