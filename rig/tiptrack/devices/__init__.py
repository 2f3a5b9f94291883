"""Device drivers. Each implements a small interface, gives every call a deadline, maps protocol errors to the
typed exceptions of :mod:`tiptrack.devices.errors` with the device's own code, and has ``safe()``. Drivers never
import :mod:`tiptrack.emulators`."""
