"""Placeholder: filled in by the allan work."""

import typer


def register(app: typer.Typer) -> None:
    """Add this command to the CLI."""
