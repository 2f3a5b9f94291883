"""``tiptrack export-raw``: a run's raw streams as one HDF5 file, for MATLAB and the other HDF5 readers.

Layout (the conventions of tiptrack.h5io: a ``format`` attribute on ``/``, one dataset per quantity, first axis
= samples)::

    /                        attributes: format = tiptrack-raw-hdf5/1, source (the run folder), streams
    /<phase>/<stream>/       one group per phase, and in it one per stream, named as its file under raw/ (a
                             stream name's '/' nest further; characters other than letters, digits, '-', '_'
                             and '.' are '_'); attributes: stream (its name as recorded), file (under raw/),
                             kind (data or events), frames (appends read back whole), rows, torn_bytes (a torn
                             tail's bytes, not exported)
    /<phase>/<stream>/<column>   a data stream's column as recorded: (rows,) or (rows, 3), (rows, 3, 3), ...
    /<phase>/<stream>/events     an event stream's events: (n,) variable-length UTF-8, one JSON object each

Types: numbers as recorded; booleans as uint8 0/1 (attribute ``logical`` = 1: MATLAB reads HDF5's boolean enum
as text); strings as variable-length UTF-8; timestamps as int64 nanoseconds since 1970 (attribute ``unit``).
MATLAB's ``h5read`` returns an (rows, 3) dataset as 3 x rows (HDF5 is row-major): transpose it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pyarrow as pa
import typer

from tiptrack.errors import InputError
from tiptrack.outputs import prepare_output
from tiptrack.records.raw import list_streams, read_stream
from tiptrack.records.raw_arrow import KEY_STREAM, SUFFIX

FORMAT = "tiptrack-raw-hdf5/1"


@dataclass(frozen=True)
class ExportedStream:
    name: str
    rows: int
    events: int
    torn_bytes: int


def _write_column(group: h5py.Group, name: str, values: np.ndarray) -> None:
    attributes: dict[str, object] = {}
    if values.dtype.kind == "U":
        group.create_dataset(name, data=values.astype(object), dtype=h5py.string_dtype())
        return
    if values.dtype.kind == "b":
        values, attributes["logical"] = values.astype(np.uint8), 1
    elif values.dtype.kind == "M":
        values, attributes["unit"] = values.astype("datetime64[ns]").astype(np.int64), "ns since 1970-01-01"
    options = {"compression": "gzip", "compression_opts": 4, "shuffle": True} if values.size else {}
    dataset = group.create_dataset(name, data=values, **options)
    dataset.attrs.update(attributes)


def _recorded_name(path: Path, listed: str) -> str:
    """The stream's name as the procedure gave it (an Arrow stream's schema keeps it), else its listed name."""
    if path.suffix != SUFFIX:
        return listed
    try:
        with pa.ipc.open_stream(pa.OSFile(str(path))) as reader:
            return (reader.schema.metadata or {}).get(KEY_STREAM, listed.encode()).decode()
    except (pa.ArrowException, OSError):
        return listed  # read_stream has reported on the file already


def export_hdf5(run_folder: Path, out: Path) -> list[ExportedStream]:
    """Write every raw stream of ``run_folder`` (DIR/SERIAL) to ``out``; written to a temporary name and renamed,
    so a failed export leaves no partial file."""
    raw = Path(run_folder) / "raw"
    if not raw.is_dir():
        raise InputError("has no raw/ folder: give a run's folder, DIR/SERIAL", where=str(run_folder))
    partial = out.with_name(out.name + ".partial")
    exported: list[ExportedStream] = []
    try:
        with h5py.File(partial, "w") as h5:
            h5.attrs["format"] = FORMAT
            h5.attrs["source"] = str(run_folder)
            for name, path in list_streams(raw).items():
                try:
                    stream = read_stream(path)
                except OSError as error:
                    raise InputError(f"cannot read the stream ({error.strerror or error})", where=str(path)) from None
                try:
                    group = h5.require_group(name)
                except (TypeError, ValueError) as error:
                    raise InputError(f"stream {name!r} collides with a column of another stream ({error})",
                                     where=str(path)) from None
                group.attrs.update({"stream": _recorded_name(path, name), "file": str(path.relative_to(raw)),
                                    "kind": "events" if stream.events and not stream.columns else "data",
                                    "frames": stream.frames, "rows": len(stream), "torn_bytes": stream.torn_bytes})
                for column, values in stream.columns.items():
                    _write_column(group, column, values)
                if stream.events:
                    group.create_dataset("events", data=[json.dumps(e) for e in stream.events],
                                         dtype=h5py.string_dtype())
                exported.append(ExportedStream(name, len(stream), len(stream.events), stream.torn_bytes))
            h5.attrs["streams"] = len(exported)
        os.replace(partial, out)
    except OSError as error:
        raise InputError(f"cannot write the HDF5 file ({error.strerror or error})", where=str(out)) from None
    finally:
        partial.unlink(missing_ok=True)
    return exported


def register(app: typer.Typer) -> None:
    """Add this command to the CLI."""

    @app.command("export-raw")
    def export_raw(
        run_folder: Path = typer.Argument(..., help="the run's folder, DIR/SERIAL (the one that holds raw/)"),
        hdf5: Path = typer.Option(..., "--hdf5", help="write the HDF5 file here"),
    ) -> None:
        """A run's raw streams as one HDF5 file: a group per phase, a dataset per column (MATLAB: h5read)."""
        out = prepare_output(hdf5, "--hdf5")
        assert out is not None
        exported = export_hdf5(run_folder, out)
        for stream in exported:
            if stream.torn_bytes:
                typer.echo(f"warning: {stream.name}: {stream.torn_bytes} torn bytes at the end (a write cut short), "
                           "not exported", err=True)
        rows, events = sum(s.rows for s in exported), sum(s.events for s in exported)
        typer.echo(f"{len(exported)} streams, {rows} rows, {events} events -> {out}")
