"""Device drivers. Each implements a small interface (interfaces.py, the contract), gives every call a deadline,
maps protocol errors to the typed exceptions of :mod:`tiptrack.devices.errors` with the device's own code, and
has ``safe()``. Drivers know only their devices' protocols: never the emulated world that may be at the other end
of the line (the import contracts of pyproject.toml, docs/architecture.md)."""
