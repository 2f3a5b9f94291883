"""``tiptrack limits``: every limit of a limits file (the shipped one by default), without running anything."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

import typer

from tiptrack.errors import InputError
from tiptrack.limits import LimitsFile, load_limits


def _number(value: float | None) -> str:
    return "" if value is None else f"{value:g}"


def limits_document(limits: LimitsFile, phase: str | None = None) -> dict[str, Any]:
    """The file as JSON: ``{version, sha256, path, description, phases: {phase: [limit, ...]}}`` (one phase, or
    every phase that judges something)."""
    if phase is not None and phase not in [p.phase for p in limits.phases]:
        raise InputError(f"unknown phase; the phases are: {', '.join(p.phase for p in limits.phases)}",
                         where="--phase", value=phase)
    phases = {p.phase: [limit.to_json() for limit in p.limits] for p in limits.phases
              if (phase is None and p.limits) or p.phase == phase}
    return {**limits.provenance(), "description": limits.description, "phases": phases}


def print_limits(document: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=f"limits {document['version']}: {document['path']} (sha256 {document['sha256'][:12]})")
    table.add_column("phase / measurement", no_wrap=True)
    table.add_column("unit", no_wrap=True)
    for column in ("low", "high", "marginal"):
        table.add_column(column, justify="right", no_wrap=True)
    table.add_column("description", overflow="fold", ratio=1)
    for phase, limits in document["phases"].items():
        table.add_row(f"[bold]{escape(phase)}[/bold]", "", "", "", "", "")
        for limit in limits:
            table.add_row(f"  {escape(limit['name'])}", escape(limit["unit"]), _number(limit["low"]),
                          _number(limit["high"]), _number(limit["marginal"]), escape(limit["description"]))
        table.add_section()
    Console().print(table)


def register(app: typer.Typer) -> None:
    """Add ``limits`` to the CLI."""

    @app.command("limits")
    def limits(
        limits_file: Optional[Path] = typer.Option(None, "--limits", help="a limits file (default: the shipped one)"),
        phase: Optional[str] = typer.Option(None, "--phase", help="only this phase's limits"),
        as_json: bool = typer.Option(False, "--json", help="print the limits as JSON instead of a table"),
    ) -> None:
        """List every limit the production run judges by: per phase and measurement its unit, low and high limits
        and marginal band, with the file's version and SHA-256. The file is checked as `tiptrack run` checks it."""
        document = limits_document(load_limits(limits_file), phase)
        if as_json:
            typer.echo(json.dumps(document, indent=2))
        else:
            print_limits(document)
