"""HDF5 recordings of IMU data: a chunked writer (used by ``imu-sim``), a validating reader of the full layout
below, and a lenient reader of just the rates (``allan``: also files recorded by other tools).

Layout (SI units; quaternions ``[w, x, y, z]``, ``q_nb`` body -> NED nav)::

    /imu/t        (N,)   s, float64, nominal sample time k/rate (end of the sample's interval)
    /imu/t_ns     (N,)   int64 ns, the same on the run's clock
    /imu/dt       (N,)   s, interval length
    /imu/dtheta   (N,3)  rad,    measured angular increment
    /imu/dvel     (N,3)  m/s,    measured velocity increment
    /imu/gyro     (N,3)  rad/s,  dtheta / dt (average rate over the interval)
    /imu/accel    (N,3)  m/s^2,  dvel / dt (average specific force)
    /imu/temp     (N,)   degC,   sensor temperature
    /truth/...    exact values at the nominal sample epochs: tip_position, tip_velocity, tip_acceleration,
                  q_nb, omega_b, omega_dot_b, imu_position, imu_velocity, imu_acceleration (N,3 / N,4) and the
                  exact increments dtheta, dvel (N,3); optionally /truth/bias/{t, gyro, accel}, the model's
                  true biases at coarser epochs
    attributes on /: format, rate_hz, spec, seed, trajectory, duration_s, lever_arm_m, case_temperature_c,
                  errors, unit_parameters_json, trajectory_options_json
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np

from tiptrack.errors import InputError

FORMAT = "tiptrack-imu/1"
IMU_DATASETS = ("t", "t_ns", "dt", "dtheta", "dvel", "gyro", "accel", "temp")
_TRIADS = ("dtheta", "dvel", "gyro", "accel")


class ImuRecordingWriter:
    """Append-only writer: ``append("imu", t=..., gyro=...)`` grows resizable, chunked datasets.

    Use as a context manager; the file is created (truncated) on entry and the attributes written at once.
    """

    def __init__(self, path: str | Path, attributes: dict[str, Any]) -> None:
        self._path = Path(path)
        self._attributes = attributes
        self._file: h5py.File | None = None

    def __enter__(self) -> ImuRecordingWriter:
        try:
            self._file = h5py.File(self._path, "w")
        except OSError as error:
            raise InputError(f"cannot write HDF5 file ({error.strerror or error})", where=str(self._path)) from None
        self._file.attrs["format"] = FORMAT
        for key, value in self._attributes.items():
            self._file.attrs[key] = value
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def set_attribute(self, key: str, value: Any) -> None:
        assert self._file is not None, "writer is not open"
        self._file.attrs[key] = value

    def append(self, group: str, **arrays: np.ndarray) -> None:
        """Append rows to the datasets ``/<group>/<name>``, creating them on first use."""
        assert self._file is not None, "writer is not open"
        for name, array in arrays.items():
            data = np.asarray(array)
            path = f"{group}/{name}"
            if path not in self._file:
                chunk_rows = max(1, min(65536, data.shape[0]))
                self._file.create_dataset(
                    path,
                    shape=(0, *data.shape[1:]),
                    maxshape=(None, *data.shape[1:]),
                    dtype=data.dtype,
                    chunks=(chunk_rows, *data.shape[1:]),
                )
            dataset = self._file[path]
            start = dataset.shape[0]
            dataset.resize(start + data.shape[0], axis=0)
            dataset[start:] = data


@dataclass(frozen=True)
class ImuRecording:
    """An IMU recording read back from HDF5 (see the module docstring for units)."""

    path: Path
    t: np.ndarray
    t_ns: np.ndarray
    dt: np.ndarray
    dtheta: np.ndarray
    dvel: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    temp: np.ndarray
    attributes: dict[str, Any]
    truth: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def rate_hz(self) -> float:
        return float(self.attributes["rate_hz"])

    @property
    def samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def unit_parameters(self) -> dict[str, Any] | None:
        text = self.attributes.get("unit_parameters_json")
        return json.loads(text) if text else None


def _attribute_value(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def _open(path: Path) -> h5py.File:
    if not path.is_file():
        raise InputError("IMU recording not found", where=str(path))
    try:
        return h5py.File(path, "r")
    except OSError:
        raise InputError("not a readable HDF5 file", where=str(path)) from None


def _first_attribute(groups: list[Any], names: tuple[str, ...]) -> Any:
    for group in groups:
        for name in names:
            if name in group.attrs:
                return _attribute_value(group.attrs[name])
    return None


def read_rate_samples(path: str | Path) -> tuple[np.ndarray, np.ndarray, float, str | None]:
    """(gyro N×3 rad/s, accel N×3 m/s², rate Hz, spec name or None) from ``/imu/gyro`` and ``/imu/accel``, the
    rate from a ``rate_hz`` (or ``sample_rate_hz``) attribute or else from ``/imu/t``. Needs nothing else of the
    layout; bad input raises :class:`InputError` naming the file and the dataset."""
    file_path = Path(path)
    where = str(file_path)
    with _open(file_path) as handle:
        arrays = {}
        for name in ("gyro", "accel"):
            key = f"imu/{name}"
            if key not in handle or not isinstance(handle[key], h5py.Dataset):
                raise InputError(f"missing dataset /{key}", where=where)
            data = np.asarray(handle[key][...], dtype=float)
            if data.ndim != 2 or data.shape[1] != 3 or data.shape[0] < 3:
                raise InputError(f"/{key} must be N×3 with N ≥ 3", where=where, value=data.shape)
            if not np.all(np.isfinite(data)):
                raise InputError(f"/{key} holds non-finite values", where=where)
            arrays[name] = data
        if arrays["gyro"].shape != arrays["accel"].shape:
            raise InputError("/imu/gyro and /imu/accel differ in shape", where=where)
        groups = [handle["imu"], handle]
        rate = _first_attribute(groups, ("rate_hz", "sample_rate_hz"))
        if rate is None and "imu/t" in handle:
            t = np.asarray(handle["imu/t"][...], dtype=float)
            if t.size >= 2 and np.all(np.diff(t) > 0):
                rate = 1.0 / float(np.median(np.diff(t)))
        if rate is None or not float(rate) > 0:
            raise InputError("no positive 'rate_hz' attribute and no usable /imu/t", where=where)
        spec = _first_attribute(groups, ("spec", "spec_name", "imu_spec"))
    return arrays["gyro"], arrays["accel"], float(rate), None if spec is None else str(spec)


def read_imu_recording(path: str | Path, *, with_truth: bool = True) -> ImuRecording:
    """Read and validate a recording. A missing file, a non-HDF5 file, a missing ``/imu`` dataset or
    inconsistent shapes raise :class:`InputError` naming the file and the dataset."""
    file_path = Path(path)
    where = str(file_path)
    with _open(file_path) as handle:
        arrays: dict[str, np.ndarray] = {}
        for name in IMU_DATASETS:
            key = f"imu/{name}"
            if key not in handle or not isinstance(handle[key], h5py.Dataset):
                raise InputError(f"missing dataset /{key}", where=where)
            arrays[name] = handle[key][()]
        samples = arrays["t"].shape[0]
        if arrays["t"].ndim != 1 or samples == 0:
            raise InputError("/imu/t must be a non-empty 1-D array", where=where)
        for name in IMU_DATASETS:
            expected = (samples, 3) if name in _TRIADS else (samples,)
            if arrays[name].shape != expected:
                raise InputError(f"/imu/{name} has shape {arrays[name].shape}, expected {expected}", where=where)
        attributes = {key: _attribute_value(value) for key, value in handle.attrs.items()}
        if "rate_hz" not in attributes:
            raise InputError("missing attribute rate_hz", where=where)
        truth: dict[str, np.ndarray] = {}
        if with_truth and "truth" in handle:
            def collect(name: str, node: Any) -> None:
                if isinstance(node, h5py.Dataset):
                    truth[name] = node[()]

            handle["truth"].visititems(collect)
    return ImuRecording(path=file_path, attributes=attributes, truth=truth, **arrays)
