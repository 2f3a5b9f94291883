"""``tiptrack msa analyse``: gauge R&R (AIAG MSA 4th ed.) of one measurement of a crossed study read from a CSV
file (units x stations x repeats). docs/msa.md defines every figure."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict
from pathlib import Path
from typing import Any, Optional

import typer

from tiptrack.analysis.msa import Anova, AnovaRow, GaugeRR, acceptance, ndc_acceptance
from tiptrack.errors import InputError
from tiptrack.outputs import prepare_output

logger = logging.getLogger(__name__)


def _g(value: float | None, digits: int = 5) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def _anova_table(title: str, rows: tuple[AnovaRow, ...]) -> Any:
    from rich.table import Table

    table = Table(title=title)
    for column in ("source", "df", "SS", "MS", "F", "p"):
        table.add_column(column, justify="left" if column == "source" else "right")
    for row in rows:
        table.add_row(row.source, str(row.df), _g(row.ss), _g(row.ms), _g(row.f, 4), _g(row.p, 3))
    return table


def _grr_table(result: GaugeRR) -> Any:
    from rich.table import Table

    table = Table(title=f"gauge R&R, {result.method} method (study variation = 6 sigma)")
    columns = ["source", "variance", "sigma", "6 sigma", "% contribution", "% study var."]
    if result.tolerance is not None:
        columns.append("% tolerance")
    for column in columns:
        table.add_column(column, justify="left" if column == "source" else "right")
    for c in result.components:
        cells = [c.name, _g(c.variance), _g(c.sigma), _g(c.study_variation), f"{c.percent_contribution:.2f}",
                 f"{c.percent_study_variation:.2f}"]
        if result.tolerance is not None:
            cells.append(f"{c.percent_tolerance:.2f}")
        table.add_row(*cells)
    return table


def _reading(result: GaugeRR) -> str:
    grr = result.component("GRR")
    parts = [f"%GRR of study variation {grr.percent_study_variation:.1f} %: "
             f"{acceptance(grr.percent_study_variation)}"]
    if grr.percent_tolerance is not None:
        parts.append(f"%GRR of tolerance {grr.percent_tolerance:.1f} %: {acceptance(grr.percent_tolerance)}")
    ndc = "unbounded (GRR = 0)" if result.ndc is None else str(result.ndc)
    parts.append(f"ndc {ndc}: {ndc_acceptance(result.ndc)} (needs >= 5)")
    return f"{result.method}: " + "; ".join(parts)


def _document(csv_file: Path, name: str, shape: tuple[int, int, int], table: Anova,
              results: list[GaugeRR]) -> dict[str, Any]:
    return {"csv": str(csv_file), "measurement": name, "parts": shape[0], "appraisers": shape[1],
            "trials": shape[2], "interaction_pooled": table.pooled,
            "anova": [asdict(r) for r in table.full],
            "anova_pooled": None if table.reduced is None else [asdict(r) for r in table.reduced],
            "results": [{**asdict(r), "acceptance_study_variation":
                         acceptance(r.component("GRR").percent_study_variation),
                         "acceptance_tolerance": None if r.tolerance is None else
                         acceptance(r.component("GRR").percent_tolerance or 0.0),
                         "acceptance_ndc": ndc_acceptance(r.ndc)} for r in results]}


def register(app: typer.Typer) -> None:
    """Add ``msa`` (``msa analyse``) to the CLI."""
    msa = typer.Typer(help="Measurement-system analysis: gauge R&R of a crossed study (units x stations x "
                           "repeats), AIAG MSA 4th ed.", no_args_is_help=True)
    app.add_typer(msa, name="msa")

    @msa.command("analyse", short_help="gauge R&R (ANOVA and average-and-range) of one measurement from a CSV")
    def analyse(
        csv_file: Path = typer.Option(..., "--csv", help="columns unit, station, repeat, measurement, value; or "
                                                         "the output of `tiptrack results export --csv`"),
        measurement: str = typer.Option(..., "--measurement", help="the measurement's name"),
        tolerance: Optional[float] = typer.Option(None, "--tolerance", help="the tolerance width USL - LSL"),
        low: Optional[float] = typer.Option(None, "--low", help="the lower specification limit"),
        high: Optional[float] = typer.Option(None, "--high", help="the upper specification limit"),
        json_file: Optional[Path] = typer.Option(None, "--json", help="write every figure as JSON"),
        plots: Optional[Path] = typer.Option(None, "--plots", help="write the PNG charts into this folder"),
    ) -> None:
        """Two-way ANOVA with interaction (pooled into the error when its p > 0.25), the variance components
        EV, AV, INT, GRR, PV, TV with % contribution, % study variation (6 sigma) and % tolerance, ndc, and the
        average-and-range method for comparison, with the AIAG reading (%GRR < 10 % acceptable, 10-30 %
        conditional, > 30 % unacceptable; ndc >= 5). With one of --low/--high the tolerance is twice the
        distance of the study mean from that limit."""
        from rich.console import Console

        from tiptrack.analysis.msa import anova, anova_gauge_rr, build_study, range_gauge_rr, tolerance_from
        from tiptrack.analysis.msa_csv import read_observations

        target = prepare_output(json_file, "--json")
        if plots is not None and plots.exists() and not plots.is_dir():
            raise InputError("is a file; give a folder", where="--plots", value=str(plots))
        study = build_study(read_observations(csv_file, measurement), where=f"{csv_file}: {measurement}")
        limits = tolerance_from(study, tolerance, low, high)
        table = anova(study)
        results = [anova_gauge_rr(study, table, limits), range_gauge_rr(study, limits)]
        p, o, r = study.shape
        console = Console()
        console.print(f"{measurement}: {p} units x {o} stations x {r} repeats"
                      + ("" if limits is None else f"; tolerance {limits.width:.6g} ({limits.basis})"))
        console.print(_anova_table("two-way ANOVA with interaction (F of unit and station against the "
                                   "interaction)", table.full))
        if table.reduced is not None:
            interaction = table.row("part x appraiser")
            console.print(_anova_table(f"interaction pooled into the error (p = {interaction.p:.3g} > 0.25)",
                                       table.reduced))
        for result in results:
            console.print(_grr_table(result))
            console.print(_reading(result))
        if target is not None:
            target.write_text(json.dumps(_document(csv_file, measurement, study.shape, table, results), indent=2))
            typer.echo(f"{target}: written")
        if plots is not None:
            from tiptrack.analysis.msa_plots import write_charts

            for path in write_charts(plots, measurement, study, results[0]):
                typer.echo(f"{path}: written")
