"""TipTrack: the hardware-in-the-loop test rig around the SDINS + multi-camera tool tracker.

The C++ core is ``tiptrack._core``; this package is the Python harness (CLI, drivers, emulators,
procedures and records).
"""

__version__ = "0.1.0"
