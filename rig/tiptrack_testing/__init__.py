"""Test support for TipTrack's own tests: emulated benches and comparisons with the emulator's truth.

Not part of the installed package. The tests find it through pytest's ``pythonpath`` (pyproject.toml); it is the
one place besides the station factory that may import both the drivers and ``tiptrack.emulators`` (the import
contracts in pyproject.toml, docs/architecture.md).
"""
