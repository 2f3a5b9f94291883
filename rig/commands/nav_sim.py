"""Placeholder: filled in by the nav_sim work."""

import typer


def register(app: typer.Typer) -> None:
    """Add this command to the CLI."""
